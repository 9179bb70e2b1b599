"""A straightforward vectorised NumPy implementation of the IT2 polynomial fuzzy model.

Written directly from the paper's equations (2)-(4) with plain products (no log space), so it is
an independent reference for the tests (on inputs where nothing underflows) and the baseline
of the speed benchmarks.
"""

from __future__ import annotations

import numpy as np

from fuzzyjax.membership import MIN_SPREAD
from fuzzyjax.polynomial import monomial_exponents


def _softplus(x):
    return np.logaddexp(0.0, x)


def params_to_numpy(params) -> dict:
    """The arrays of a :class:`fuzzyjax.Params` as a dict of float64 NumPy arrays."""
    s = params.scaler
    out = {
        k: np.asarray(getattr(params, k), np.float64)
        for k in ("centres", "raw_sigma", "raw_uncertainty", "theta", "raw_b")
    }
    out.update({k: np.asarray(getattr(s, k), np.float64) for k in ("z_mean", "z_scale", "u_scale", "y_scale")})
    out.update(membership=params.membership, degree=params.degree)
    return out


def firing_interval(p: dict, z: np.ndarray):
    """Lower / upper firing strengths ``(N, R)`` as products of memberships (eq. 2)."""
    zs = (z - p["z_mean"]) / p["z_scale"]
    d = zs[:, None, :] - p["centres"][None]  # (N, R, d)
    sigma = _softplus(p["raw_sigma"]) + MIN_SPREAD
    unc = _softplus(p["raw_uncertainty"])
    if p["membership"] == "gauss_std":
        lo = np.exp(-(d**2) / (2 * sigma**2))
        hi = np.exp(-(d**2) / (2 * (sigma + unc) ** 2))
    elif p["membership"] == "gauss_mean":
        g_left = np.exp(-((d + unc) ** 2) / (2 * sigma**2))
        g_right = np.exp(-((d - unc) ** 2) / (2 * sigma**2))
        lo = np.minimum(g_left, g_right)
        hi = np.where(np.abs(d) <= unc, 1.0, np.maximum(g_left, g_right))
    else:
        lo = hi = np.exp(-(d**2) / (2 * sigma**2))
    return lo.prod(-1), hi.prod(-1)


def consequent_features(p: dict, z: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Regressors ``poly(z_std) ⊗ u_std``, ``(N, P*q)``, in the layout of the rule coefficients."""
    zs = (z - p["z_mean"]) / p["z_scale"]
    us = u / p["u_scale"]
    e = monomial_exponents(z.shape[1], p["degree"])
    phi = np.prod(zs[:, None, :] ** e[None], axis=-1)  # (N, P)
    return (phi[:, :, None] * us[:, None, :]).reshape(z.shape[0], -1)


def rule_outputs(p: dict, z: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Consequents of all rules ``(N, R, m)`` in output units / y_scale."""
    r, m, k = p["theta"].shape
    # one BLAS matmul (an einsum over three indices would not call BLAS: a slow, unfair reference)
    return (consequent_features(p, z, u) @ p["theta"].reshape(r * m, k).T).reshape(-1, r, m)


def predict_b_weighted(p: dict, z: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Eq. (3)-(4): ``sum_l w~_l y_l / sum_l w~_l`` with ``w~ = w_lo b + w_hi (1 - b)``; ``(N, m)``."""
    lo, hi = firing_interval(p, z)
    b = 1.0 / (1.0 + np.exp(-p["raw_b"]))  # (R, m_b)
    wt = lo[:, :, None] * b[None] + hi[:, :, None] * (1 - b[None])
    y = rule_outputs(p, z, u)
    return (wt * y).sum(1) / wt.sum(1) * p["y_scale"]


def karnik_mendel_iterative(w_lo: np.ndarray, w_hi: np.ndarray, y: np.ndarray, max_iter: int = 100):
    """The classical iterative KM algorithm (Mendel 2017, Alg. 7.1) for one output: ``(N, R)`` in,
    ``(y_l, y_r)`` each ``(N,)`` out. Python loop over iterations, vectorised over samples."""
    order = np.argsort(y, axis=1)
    ys = np.take_along_axis(y, order, 1)
    lo = np.take_along_axis(w_lo, order, 1)
    hi = np.take_along_axis(w_hi, order, 1)
    idx = np.arange(ys.shape[1])[None]

    def solve(left_is_hi: bool):
        w = 0.5 * (lo + hi)
        yc = (w * ys).sum(1) / w.sum(1)
        for _ in range(max_iter):
            k = (ys <= yc[:, None]).sum(1, keepdims=True)  # rules left of the switch point
            left = idx < k
            w = np.where(left, hi if left_is_hi else lo, lo if left_is_hi else hi)
            new = (w * ys).sum(1) / w.sum(1)
            if np.allclose(new, yc, rtol=0, atol=1e-12):
                break
            yc = new
        return new

    return solve(True), solve(False)


def predict_interval_km(p: dict, z: np.ndarray, u: np.ndarray):
    """Karnik–Mendel output interval ``(lower, upper)``, each ``(N, m)``, by the iterative KM of
    :func:`karnik_mendel_iterative` on each output."""
    lo, hi = firing_interval(p, z)
    y = rule_outputs(p, z, u)  # (N, R, m)
    bounds = [karnik_mendel_iterative(lo, hi, y[:, :, j]) for j in range(y.shape[2])]
    lower, upper = (np.stack(b, axis=1) * p["y_scale"] for b in zip(*bounds))
    return lower, upper
