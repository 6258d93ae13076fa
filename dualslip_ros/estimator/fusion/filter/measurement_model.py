"""The intent filter's state layout and the two measurements a step makes of it.

State ``x = (v, theta, b_z, s, e_v, e_theta)`` (library units): the intended speed along the ground and the
slope (:data:`INTENT`), the CoM velocity's vertical offset ``b_z`` and horizontal scale error ``s``
(:data:`BIASES`: ``v_z,meas = v_z + b_z``, ``v_x,meas = (1 + s) v_x``), and the templates' error
``e = (e_v, e_theta)`` (:data:`ERRORS`).

Contract, the measurement models a step's two measurements follow:

* the template match ``m = H_T x - c b_z,used`` with :data:`TEMPLATE_H` ``H_T``: ``(v + e_v, theta +
  e_theta)``, plus ``c b_z`` once the filter sets the ``b_z`` column to the match's coupling ``c = d m / d
  b_z`` (the match made on a velocity corrected by ``b_z,used`` moves with the offset left);
* the step's mean CoM velocity (world ``(v_x, v_z)``), :func:`kinematic_model`
  ``h(x) = ((1 + s) v cos theta, v sin theta + b_z)``: over a periodic step the CoM returns to its height
  above the ground, so the mean velocity lies along the ground; :func:`kinematic_jacobian` is ``dh/dx``
  and :func:`velocity_less_biases` inverts the biases' part (``h`` at ``b_z = s = 0``);
* :func:`step_information` - the Fisher information of one step about ``(v, theta, b_z, s)``: which of them
  a step's measurements can tell apart.
"""

from __future__ import annotations

import math

import numpy as np

N = 6  # the state's size
INTENT, BIASES, ERRORS = slice(0, 2), slice(2, 4), slice(4, 6)
TEMPLATE_H = np.zeros(
    (2, N)
)  # the template match's H without a coupling: the intent plus the templates' error
TEMPLATE_H[0, 0] = TEMPLATE_H[1, 1] = TEMPLATE_H[0, 4] = TEMPLATE_H[1, 5] = 1.0


def kinematic_model(x: np.ndarray) -> np.ndarray:
    """``h(x) = ((1 + s) v cos theta, v sin theta + b_z)``: the step's mean CoM velocity the state
    predicts."""
    v, th, bz, sc = (float(a) for a in x[:4])
    return np.array([(1.0 + sc) * v * math.cos(th), v * math.sin(th) + bz])


def kinematic_jacobian(v: float, th: float, sc: float) -> np.ndarray:
    """``dh/dx`` (2, N) of :func:`kinematic_model` at speed ``v``, slope ``th`` and scale error ``sc``."""
    c, sn = math.cos(th), math.sin(th)
    jac = np.zeros((2, N))
    jac[0, :4] = ((1.0 + sc) * c, -(1.0 + sc) * v * sn, 0.0, v * c)
    jac[1, :4] = (sn, v * c, 1.0, 0.0)
    return jac


def velocity_less_biases(y: np.ndarray, b_z: float, scale: float) -> tuple[float, float]:
    """A measured mean CoM velocity ``y`` = ``(v_x, v_z)`` with the biases ``b_z`` (vertical offset) and
    ``scale`` (horizontal scale error) taken off: ``(v_x / (1 + s), v_z - b_z)``."""
    return y[0] / (1.0 + scale), y[1] - b_z


def step_information(
    r_t: np.ndarray | None, x: np.ndarray, r_k: np.ndarray, coupling: np.ndarray | None = None
) -> np.ndarray:
    """Fisher information (4, 4) of one step about ``(v, theta, b_z, s)`` at ``x`` (the template error known):
    ``H_T^T R_T^-1 H_T`` of the template match (None: no template) plus ``H_K^T R_K^-1 H_K`` of the mean CoM
    velocity. ``coupling`` (2,): ``d m / d b_z`` of the match (its ``H_T`` column of ``b_z``). Without the
    template its rank is 2: the mean velocity alone cannot tell a bias from an intent; nor can a template that
    moves with the bias as the mean velocity does (``sin theta c_v + v cos theta c_theta = 1``: rank 3)."""
    jac = kinematic_jacobian(float(x[0]), float(x[1]), float(x[3]))[:, :4]
    info = jac.T @ np.linalg.solve(r_k, jac)
    if r_t is not None:
        h = TEMPLATE_H[:, :4].copy()
        if coupling is not None:
            h[:, 2] = coupling
        info = info + h.T @ np.linalg.solve(r_t, h)
    return info
