"""The templates of every stiffness slice for one wearer: what the step path matches a step against."""

from __future__ import annotations

from dataclasses import dataclass

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.matching.template_bank import TemplateBank
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.stiffness_set import StiffnessSet
from dualslip_ros.model.similarity import WearerScaling


def template_bank(
    library: GaitLibrary, wearer: WearerScaling, config: EstimatorConfig, offset_free: bool
) -> TemplateBank:
    """The library's templates for the wearer's contact thresholds (the estimator's and the step path's)."""
    on = config.contact_threshold / wearer.weight
    return TemplateBank(
        library,
        on,
        on * config.contact_hysteresis,
        config.bins_per_phase,
        config.model_error_scale,
        config.outlier_threshold,
        config.member_sd,
        config.tangent_sd,
        offset_free,
    )


@dataclass(frozen=True)
class SliceBanks:
    """The templates of every stiffness slice: ``comparable`` on the slices' common grid (whose fits the
    stiffness is found from), ``full`` the one a slice's measurement comes from (the primary at its own
    resolution; the same object as ``comparable`` for the others)."""

    comparable: tuple[TemplateBank, ...]
    full: tuple[TemplateBank, ...]

    @property
    def size(self) -> int:
        return len(self.full)

    @property
    def offset_free(self) -> bool:
        return self.full[0].offset_free


def slice_banks(
    stiffness_set: StiffnessSet, wearer: WearerScaling, config: EstimatorConfig, offset_free: bool
) -> SliceBanks:
    """The set's templates for the wearer's contact thresholds (:func:`template_bank` for each slice)."""
    full = [template_bank(lib, wearer, config, offset_free) for lib in stiffness_set.libraries]
    if stiffness_set.size == 1:
        return SliceBanks(tuple(full), tuple(full))
    comparable = list(full)
    p = stiffness_set.primary
    comparable[p] = template_bank(stiffness_set.comparable()[p], wearer, config, offset_free)
    return SliceBanks(tuple(comparable), tuple(full))
