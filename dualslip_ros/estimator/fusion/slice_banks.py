"""The templates of every stiffness slice for one wearer: what the step path matches a step against."""

from __future__ import annotations

from dataclasses import dataclass

from dualslip_ros.estimator.matching.template_bank import TemplateBank
from dualslip_ros.estimator.part_settings import BankSettings
from dualslip_ros.library.stiffness_set import StiffnessSet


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


def slice_banks(stiffness_set: StiffnessSet, settings: BankSettings) -> SliceBanks:
    """The set's templates for the wearer's contact thresholds (``settings``, :func:`..part_settings
    .bank_settings`), one :class:`~..matching.template_bank.TemplateBank` per slice."""
    full = [TemplateBank.of(lib, settings) for lib in stiffness_set.libraries]
    if stiffness_set.size == 1:
        return SliceBanks(tuple(full), tuple(full))
    comparable = list(full)
    p = stiffness_set.primary
    comparable[p] = TemplateBank.of(stiffness_set.comparable()[p], settings)
    return SliceBanks(tuple(comparable), tuple(full))
