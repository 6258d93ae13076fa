"""Whether a library's gaits are the wearer's: the dimensionless stiffness check and its message.

By dynamic similarity (:mod:`dualslip_ros.model.similarity`) a library's gaits are a wearer's when the two
share the dimensionless leg stiffness ``k~ = k L / (m g)``. With a single library (no stiffness slices to
find the wearer's from the steps) a told ``k~`` far from the library's is flagged: the estimator's
``stiffness_mismatch`` flag and its note, the node's start log and diagnostics, all with the one text of
:func:`stiffness_message`.
"""

from __future__ import annotations

# The relative difference of k~ beyond which it is flagged (EstimatorConfig.stiffness_tolerance's default):
# the wearer walks matched against a library 15-25 % off their k~ had their template speed 0.05-0.14 m/s off
# (slope within 0.15 deg; doc/stiffness.md, "The stiffness axis"), several times the templates' calibrated
# error of 0.012 m/s: beyond 25 % the library's gaits are not the wearer's.
STIFFNESS_TOLERANCE = 0.25


def stiffness_mismatch(
    wearer_stiffness: float, library_stiffness: float, tolerance: float = STIFFNESS_TOLERANCE
) -> bool:
    """Whether the wearer's dimensionless stiffness differs from the library's by more than ``tolerance``
    (relative); False when the library's is not a positive number (nothing to compare with)."""
    if not library_stiffness > 0.0:
        return False
    return abs(wearer_stiffness / library_stiffness - 1.0) > tolerance


def stiffness_message(wearer_stiffness: float, library_stiffness: float) -> str:
    """The warning for :func:`stiffness_mismatch`."""
    return (
        f"wearer's dimensionless stiffness k L/(m g) = {wearer_stiffness:.3g} is far from the library's "
        f"{library_stiffness:.3g}: the library's gaits may not be the wearer's"
    )
