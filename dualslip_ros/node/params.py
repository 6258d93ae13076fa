"""The intent node's ROS parameters: one table of names, defaults, units and ranges.

Every parameter is declared from :data:`NODE_PARAMETERS` with a ``ParameterDescriptor`` (description,
unit in the description, ``FloatingPointRange`` for numbers) and validated a second time by
:func:`check_parameter`, so that an out-of-range value is refused with a message that states the range
whether it comes from ``--ros-args -p`` at startup or from a ``set_parameters`` request at run time.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator.config import (
    COM_SOURCES,
    DEFAULT_COM_SOURCE,
    EstimatorConfig,
    com_source_priors,
    with_com_source,
)
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.model.similarity import WearerScaling

PRESET = -1.0  # com_offset_sd / com_scale_sd: take com_source's value
STIFFNESS_PRIOR_SD = 0.2  # relative sd of a told leg_stiffness: walking stiffness is seldom known better


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter. ``low``/``high`` (inclusive) apply to float parameters only."""

    name: str
    default: float | str | bool
    description: str
    unit: str = ""
    low: float = -math.inf
    high: float = math.inf
    preset: bool = False  # -1 also allowed: "take com_source's value" (the range then starts at 0)
    unset: bool = False  # 0 also allowed: "not told" (the range then starts at 0)

    @property
    def is_float(self) -> bool:
        return isinstance(self.default, float)

    def range_text(self) -> str:
        """The allowed range as users read it, e.g. ``[20.0, 250.0] kg``."""
        unit = f" {self.unit}" if self.unit else ""
        if self.preset:
            return f"-1 or [0, {self.high:g}]{unit}"
        if self.unset:
            return f"0 (unset) or [{self.low:g}, {self.high:g}]{unit}"
        return f"[{self.low:g}, {self.high:g}]{unit}"


NODE_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "library",
        "",
        "gait library .npz file (one leg stiffness), or a directory of stiffness slices; empty = the "
        "embedded set (the default library and its slices, k L/(m g) 16-36)",
    ),
    ParameterSpec("body_mass", 80.0, "wearer's body mass", "kg", 20.0, 250.0),
    ParameterSpec("leg_length", 1.0, "wearer's leg length (hip joint to ground, standing)", "m", 0.4, 1.5),
    ParameterSpec(
        "leg_stiffness",
        0.0,
        "wearer's leg spring stiffness, if known: a prior of the estimate (20 % sd); 0: unset, the "
        "estimator finds it from the steps",
        "N/m",
        1000.0,
        200000.0,
        unset=True,
    ),
    ParameterSpec("world_frame", "odom", "frame_id the inputs must carry and the intent is published in"),
    ParameterSpec(
        "contact_threshold",
        60.0,
        "GRF normal to the ground above which a foot is in contact",
        "N",
        1.0,
        1000.0,
    ),
    ParameterSpec(
        "stale_timeout",
        0.25,
        "an input stream silent for longer than this withholds actuation",
        "s",
        0.01,
        5.0,
    ),
    ParameterSpec(
        "com_source",
        DEFAULT_COM_SOURCE,
        "what estimates the com input: motion_capture (drift-free), imu (vertical offset and horizontal "
        "scale possible), odometry (horizontal scale possible); sets com_offset_sd and com_scale_sd",
    ),
    ParameterSpec(
        "com_offset_sd",
        PRESET,
        "expected vertical offset of the CoM velocity; -1: com_source's (imu 0.02, else 0); widens the "
        "published slope sd by about offset / speed, never moves the estimate",
        "m/s",
        PRESET,
        0.5,
        preset=True,
    ),
    ParameterSpec(
        "com_scale_sd",
        PRESET,
        "expected relative scale error of the CoM's horizontal velocity; -1: com_source's (imu, odometry "
        "0.02, motion_capture 0); 0 turns off its measurement against the GRF impulse",
        "",
        PRESET,
        0.5,
        preset=True,
    ),
    ParameterSpec("diagnostics_period", 1.0, "period of the diagnostics message", "s", 0.1, 10.0),
    ParameterSpec("publish_preview", True, "publish actuation/preview (next step's free-length schedule)"),
    ParameterSpec(
        "provisional_estimates",
        True,
        "publish a provisional intent estimate within each step, at leg B's mid-stance; the actuation "
        "follows the whole steps' estimates alone",
    ),
)
"""All parameters of ``intent_node`` in declaration order (the README's Parameters section has the same
table)."""

SPECS_BY_NAME: dict[str, ParameterSpec] = {spec.name: spec for spec in NODE_PARAMETERS}


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: type, description with unit and range, float range if any."""
    text = spec.description
    if spec.is_float:
        text = f"{text}; {spec.range_text()}"
        low = 0.0 if spec.unset else spec.low
        rng = FloatingPointRange(from_value=low, to_value=spec.high, step=0.0)
        return ParameterDescriptor(
            name=spec.name, type=ParameterType.PARAMETER_DOUBLE, description=text, floating_point_range=[rng]
        )
    kind = ParameterType.PARAMETER_BOOL if isinstance(spec.default, bool) else ParameterType.PARAMETER_STRING
    return ParameterDescriptor(name=spec.name, type=kind, description=text)


def check_parameter(spec: ParameterSpec, value: object) -> str | None:
    """Why ``value`` is not acceptable for ``spec`` (one line naming the range), or None if it is."""
    if spec.is_float:
        if isinstance(value, bool) or not isinstance(value, float):
            hint = f" (write {value}.0)" if isinstance(value, int) and not isinstance(value, bool) else ""
            return (
                f"parameter {spec.name} must be a floating-point number in {spec.range_text()}{hint}, "
                f"got {value!r}"
            )
        if spec.unset and value == 0.0:
            return None
        if not (math.isfinite(value) and spec.low <= value <= spec.high):
            return f"parameter {spec.name} = {value!r} is out of range {spec.range_text()}"
        if spec.preset and PRESET < value < 0.0:
            return f"parameter {spec.name} = {value!r} is out of range {spec.range_text()}"
        return None
    if isinstance(spec.default, bool):
        return (
            None if isinstance(value, bool) else f"parameter {spec.name} must be true or false, got {value!r}"
        )
    if not isinstance(value, str):
        return f"parameter {spec.name} must be a string, got {value!r}"
    if spec.name == "com_source" and value not in COM_SOURCES:
        return f"parameter com_source must be one of {', '.join(COM_SOURCES)}, got {value!r}"
    if spec.name == "world_frame" and (not value or value.startswith("/") or any(c.isspace() for c in value)):
        return (
            f"parameter world_frame must be a non-empty frame id without '/' prefix or spaces, got {value!r}"
        )
    return None


def check_parameters(parameters: list[Parameter]) -> str | None:
    """The first problem among ``parameters`` (ours only; others such as use_sim_time pass), or None."""
    for param in parameters:
        spec = SPECS_BY_NAME.get(param.name)
        if spec is not None:
            problem = check_parameter(spec, param.value)
            if problem is not None:
                return problem
    return None


@dataclass(frozen=True)
class NodeSettings:
    """The node's parameter values, validated (build with :func:`settings_from`)."""

    library: str
    body_mass: float
    leg_length: float
    leg_stiffness: float
    world_frame: str
    contact_threshold: float
    stale_timeout: float
    com_source: str
    com_offset_sd: float
    com_scale_sd: float

    @property
    def com_priors(self) -> tuple[float, float]:
        """``(offset sd m/s, scale sd)``: com_source's preset, each overridden unless -1."""
        offset = None if self.com_offset_sd == PRESET else self.com_offset_sd
        scale = None if self.com_scale_sd == PRESET else self.com_scale_sd
        return com_source_priors(self.com_source, offset, scale)

    diagnostics_period: float
    publish_preview: bool
    provisional_estimates: bool

    @functools.cached_property
    def world_frame_bytes(self) -> bytes:
        """``world_frame`` as the bytes the node's CDR decoders compare frame ids with (encoded once)."""
        return self.world_frame.encode()


def estimator_config(settings: NodeSettings) -> EstimatorConfig:
    """The estimator's configuration from the node's settings: contact threshold, stale timeout, the CoM
    source's priors, a told leg_stiffness as a prior of STIFFNESS_PRIOR_SD, and the provisional estimates
    on or off."""
    s = settings
    config = replace(
        EstimatorConfig(),
        contact_threshold=s.contact_threshold,
        stale_timeout=s.stale_timeout,
        stiffness_prior_sd=STIFFNESS_PRIOR_SD if s.leg_stiffness > 0.0 else 0.0,
        provisional=s.provisional_estimates,
    )
    return with_com_source(config, *s.com_priors)


def wearer_of(settings: NodeSettings, library: GaitLibrary) -> WearerScaling:
    """The wearer as told; an unset leg_stiffness stands in as ``library``'s k L/(m g) (the estimator then
    finds the wearer's own from the steps, and the told value is no prior)."""
    s = settings
    k = s.leg_stiffness
    if k == 0.0:
        k = library.dimensionless_stiffness * s.body_mass * library.gravity / s.leg_length
    return WearerScaling(body_mass=s.body_mass, leg_length=s.leg_length, leg_stiffness=k)


def settings_from(values: dict[str, object]) -> NodeSettings:
    """Validated settings from parameter values by name; raises ParameterError naming the range."""
    for name, value in values.items():
        spec = SPECS_BY_NAME.get(name)
        if spec is not None:
            problem = check_parameter(spec, value)
            if problem is not None:
                raise ParameterError(problem)
    missing = [spec.name for spec in NODE_PARAMETERS if spec.name not in values]
    if missing:
        raise ParameterError(f"parameters missing: {', '.join(missing)}")
    # The ignore: ``values`` is dict[str, object]; check_parameter above has checked each value's type
    # against its spec, which mypy cannot follow through the table.
    return NodeSettings(**{spec.name: values[spec.name] for spec in NODE_PARAMETERS})  # type: ignore[arg-type]


ESTIMATOR_PARAMETERS = (
    "library",
    "body_mass",
    "leg_length",
    "leg_stiffness",
    "contact_threshold",
    "stale_timeout",
    "com_source",
    "com_offset_sd",
    "com_scale_sd",
)
"""The parameters the node's estimator is built from: a change of any of them restarts it."""


def estimator_changes(old: NodeSettings, new: NodeSettings) -> list[str]:
    """The names of :data:`ESTIMATOR_PARAMETERS` whose value differs between ``old`` and ``new``."""
    return [name for name in ESTIMATOR_PARAMETERS if getattr(old, name) != getattr(new, name)]


def declare_parameters(node: Node) -> NodeSettings:
    """Declare every parameter on ``node`` with its descriptor; an out-of-range override raises
    ParameterError.

    The override is first read without type or range checks so the refusal can name the range in our
    words (rclpy's own refusal is an exception tuple), then the parameter is declared for real.
    """
    values: dict[str, object] = {}
    for spec in NODE_PARAMETERS:
        raw = node.declare_parameter(spec.name, spec.default, ParameterDescriptor(dynamic_typing=True)).value
        problem = check_parameter(spec, raw)
        if problem is not None:
            raise ParameterError(problem)
        node.undeclare_parameter(spec.name)
        values[spec.name] = node.declare_parameter(
            spec.name, raw, descriptor(spec), ignore_override=True
        ).value
    return settings_from(values)
