"""The compiled look-ahead of ``navigation_lookahead`` (:func:`baselines.rl.features.arc_clearances` as one numba loop).

The numpy form builds (samples, batch, arcs, obstacles) temporaries and pays numpy's per-call overhead
some sixty times a call, which dominates a rollout step's batch of 8 and an evaluation's batch of 1.
:func:`arc_clearances` here walks the same arcs pair by pair with the package's scalar formulas, compiled
as they are: :func:`mca_gym.simulator.vehicle.rate_limit` and
:func:`~mca_gym.simulator.vehicle.integrate_arc` (eq. 6), and the evolute iteration of
:func:`mca_gym.batched.numba_kernels._ellipse_distance` (compiled here with numpy's error model, so that the
0/0 at a circle's centre gives NaN, replaced by -min(a, b) as in the numpy form). The two forms agree to
~1e-12 (libm rounding), which ``tests/test_lookahead.py`` checks.

Selected with :func:`baselines.rl.features.set_lookahead_backend` (``train --lookahead-backend numba``);
the default stays numpy, the form the shipped entries were evaluated with. Needs numba (the ``fast`` extra).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mca_gym.batched.contacts import EVOLUTE_ITERATIONS
from mca_gym.batched.numba_kernels import _ellipse_distance
from mca_gym.simulator.vehicle import VehicleParams, integrate_arc, rate_limit

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_arc = _jit(integrate_arc)
_rate = _jit(rate_limit)
_distance = _jit(_ellipse_distance.py_func)


@_jit
def _clearances(rows, mask, ego, targets, steer_rate_max, wheelbase, radius, horizon, n_samples, cap, iterations, least, first):
    """Fill ``least`` and ``first`` (batch, arcs) in place (see :func:`arc_clearances`).

    Per arc point, every real ellipse gets the bounds centre distance minus its larger / smaller semi-axis
    on the signed boundary distance; only those whose lower bound is below both the least upper bound and
    ``cap`` + R_R are refined by the evolute iteration. The others cannot be nearer below the cap (a circle's
    two bounds meet at its distance), so the capped clearance is the numpy form's, which refines every pair
    below ``cap`` + R_R.
    """
    dt = horizon / n_samples
    batch, n_arcs = targets.shape
    n_rows = rows.shape[1]
    cos_phi, sin_phi = np.empty(n_rows), np.empty(n_rows)
    lower = np.empty(n_rows)
    for i in range(batch):
        for m in range(n_rows):
            phi = 0.5 * math.atan2(rows[i, m, 3], rows[i, m, 2])
            cos_phi[m], sin_phi[m] = math.cos(phi), math.sin(phi)
        v = ego[i, 0]
        for j in range(n_arcs):
            x, y, theta, gamma = 0.0, 0.0, 0.0, ego[i, 1]
            low, hit = cap, math.inf
            for k in range(n_samples):
                gamma = _rate(gamma, targets[i, j], steer_rate_max, dt)
                x, y, theta = _arc(x, y, theta, v, gamma, wheelbase, dt)
                t = dt * (k + 1)
                bound = cap + radius
                for m in range(n_rows):
                    lower[m] = math.inf
                    if mask[i, m] > 0.5:
                        r = math.hypot(x - (rows[i, m, 0] + rows[i, m, 6] * t), y - (rows[i, m, 1] + rows[i, m, 7] * t))
                        a, b = rows[i, m, 4], rows[i, m, 5]
                        lower[m] = r - max(a, b)
                        bound = min(bound, r - min(a, b))
                nearest = math.inf
                for m in range(n_rows):
                    d = lower[m]
                    if d < bound:
                        rx = x - (rows[i, m, 0] + rows[i, m, 6] * t)
                        ry = y - (rows[i, m, 1] + rows[i, m, 7] * t)
                        a, b, c, s = rows[i, m, 4], rows[i, m, 5], cos_phi[m], sin_phi[m]
                        d = _distance(c * rx + s * ry, -s * rx + c * ry, a, b, iterations)
                        if math.isnan(d):
                            d = -min(a, b)
                    nearest = min(nearest, d)
                clearance = min(nearest - radius, cap)
                low = min(low, clearance)
                if clearance < 0.0 and hit == math.inf:
                    hit = t
            least[i, j], first[i, j] = low, hit


def arc_clearances(
    rows: np.ndarray,
    mask: np.ndarray,
    ego: np.ndarray,
    targets: np.ndarray,
    vehicle: VehicleParams,
    horizon: float,
    n_samples: int,
    cap: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`baselines.rl.features.arc_clearances`, compiled: same arguments, same (least, first) (batch, n_arcs)."""
    rows, mask, ego, targets = (np.ascontiguousarray(x, dtype=np.float64) for x in (rows, mask, ego, targets))
    least, first = np.empty(targets.shape), np.empty(targets.shape)
    _clearances(
        rows, mask, ego, targets, float(vehicle.steer_rate_max), float(vehicle.wheelbase), float(vehicle.radius),
        float(horizon), int(n_samples), float(cap), EVOLUTE_ITERATIONS, least, first,
    )  # fmt: skip
    return least, first
