"""The small linear algebra the intent filter's updates are made of.

Contract:

* :func:`inv2` - the inverse of a 2 x 2 matrix by its adjugate, ``[[d, -b], [-c, a]] / (a d - b c)``; not
  finite (inf or NaN, no exception) where the matrix is singular. Every innovation covariance of the filter
  is 2 x 2 (a template match, a mean velocity), and LAPACK's call overhead was most of a step's filter time.
* :func:`joseph` - the covariance after an update with gain ``K`` and state map ``A = I - K H``,
  ``A P A^T + K R K^T``, symmetrised: valid for any gain, so it also carries the error covariance ``P_err``
  whose gains are another covariance's.
"""

from __future__ import annotations

import numpy as np


def inv2(a: np.ndarray) -> np.ndarray:
    """The inverse of the 2 x 2 matrix ``a`` by its adjugate; not finite where ``a`` is singular."""
    (a00, a01), (a10, a11) = a.tolist()
    det = a00 * a11 - a01 * a10
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.array([[a11, -a01], [-a10, a00]]) / det


def joseph(
    a: np.ndarray, k: np.ndarray, r: np.ndarray, covs: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, ...]:
    """``A P A^T + K R K^T`` (symmetrised) of each ``P`` in ``covs``: the Joseph form, the error covariance
    after an update with gain ``K`` whichever gain it is."""
    noise = k @ r @ k.T
    out = []
    for p in covs:
        q = a @ p @ a.T + noise
        out.append(0.5 * (q + q.T))
    return tuple(out)
