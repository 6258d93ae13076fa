"""The CoM from markers and its velocity from positions.

* :func:`centroid`: the mean of a marker set, per sample (the pelvis markers' centroid is the usual proxy
  of the walking CoM; a file that holds a whole-body CoM trajectory is better).
* :func:`smoothed_velocity`: a zero-lag low-pass, then a central difference. The low-pass is a 2nd-order
  Butterworth filter run forwards and backwards (``scipy.signal.filtfilt``): a 4th-order response with
  no phase lag, -6 dB at the cut-off (6 Hz by default, the usual cut-off for walking markers: the CoM's
  motion lies below it at step frequencies of 1.6-2.2 Hz and their first harmonics). The difference is
  ``numpy.gradient`` over the stamps: ``(p[i+1] - p[i-1]) / (t[i+1] - t[i-1])`` inside, one-sided at the
  two ends.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, filtfilt

from dualslip_ros.errors import RecordingError

FILTER_ORDER = 2  # per pass; forwards and backwards make it 4th order, zero lag


def centroid(markers: np.ndarray) -> np.ndarray:
    """``(n, 3)`` mean of ``(n, k, 3)`` marker positions."""
    return np.asarray(markers, dtype=np.float64).mean(axis=1)


def smoothed_velocity(source: object, t: np.ndarray, position: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """``(n, 3)`` velocity (units of ``position`` per second) of ``position`` sampled at ``t``: see the
    module docstring."""
    dt = float(np.median(np.diff(t)))
    rate = 1.0 / dt
    if cutoff_hz >= 0.5 * rate:
        raise RecordingError(
            source, "CoM", f"the cut-off {cutoff_hz:g} Hz is at or above half the sample rate {rate:.4g} Hz"
        )
    b, a = butter(FILTER_ORDER, cutoff_hz / (0.5 * rate))
    pad = 3 * max(len(a), len(b))
    if len(t) <= pad:
        raise RecordingError(
            source, "CoM", f"{len(t)} samples are too few to filter (more than {pad} needed)"
        )
    smooth = filtfilt(b, a, np.asarray(position, dtype=np.float64), axis=0)
    return np.gradient(smooth, t, axis=0)
