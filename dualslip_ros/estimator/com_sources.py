"""The CoM-velocity sources the estimator knows: what each may be off by, and the configuration for one.

A ``com`` input is estimated by something: motion capture, an IMU-integrated filter, leg or wheel odometry.
Each may carry a vertical offset of the velocity (m/s) and a relative scale error of its horizontal part;
:data:`COM_SOURCES` holds the first standard deviations the estimator assumes for each kind
(``EstimatorConfig.bias_vertical_sd``, ``bias_scale_sd``), :func:`com_source_priors` one preset's with
overrides, and :func:`with_com_source` the configuration for a source (the node's ``com_source``,
``com_offset_sd``, ``com_scale_sd``; ``accuracy``'s ``matched_source``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from dualslip_ros.errors import ParameterError

if TYPE_CHECKING:
    from dualslip_ros.estimator.config import EstimatorConfig

COM_SOURCES: dict[str, tuple[float, float]] = {
    "motion_capture": (0.0, 0.0),
    "imu": (0.02, 0.02),
    "odometry": (0.0, 0.02),
}
"""What each kind of CoM velocity source may be off by: ``(vertical offset sd m/s, horizontal scale sd)``.
Motion capture (or a treadmill's belt speed with a marker height) is drift-free; an IMU-integrated
estimate drifts in height (offset) and takes its horizontal speed from a stride model or a calibrated
filter (scale); leg or wheel odometry is scaled horizontally and follows the ground in height."""
DEFAULT_COM_SOURCE = "imu"  # the widest: costs a drift-free source nothing in the estimate (see the README)


def com_source_priors(
    source: str, offset_sd: float | None = None, scale_sd: float | None = None
) -> tuple[float, float]:
    """``(offset_sd, scale_sd)`` of the preset ``source`` (:data:`COM_SOURCES`), either overridden where
    given; raises ParameterError naming the presets for an unknown one."""
    if source not in COM_SOURCES:
        raise ParameterError(f"com_source {source!r} is not one of {', '.join(COM_SOURCES)}")
    preset = COM_SOURCES[source]
    return (
        preset[0] if offset_sd is None else float(offset_sd),
        preset[1] if scale_sd is None else float(scale_sd),
    )


def with_com_source(config: EstimatorConfig, offset_sd: float, scale_sd: float) -> EstimatorConfig:
    """``config`` for a CoM velocity source whose vertical offset (m/s) and horizontal scale error have the
    first standard deviations ``offset_sd`` and ``scale_sd`` (the node's ``com_offset_sd``, ``com_scale_sd``).
    A zero holds that bias state at zero: no prior and no random walk (a drift-free source does not drift
    either)."""
    return replace(
        config,
        bias_vertical_sd=offset_sd,
        bias_scale_sd=scale_sd,
        bias_vertical_walk=config.bias_vertical_walk if offset_sd > 0.0 else 0.0,
        bias_scale_walk=config.bias_scale_walk if scale_sd > 0.0 else 0.0,
    )
