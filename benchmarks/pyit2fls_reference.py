"""pyit2fls (Haghrah et al., ``pip install pyit2fls``) as an independent reference.

Its :class:`pyit2fls.IT2TSK` evaluates the memberships at the crisp inputs (no discretised
universe of discourse: the ``domain`` of its fuzzy sets is only used for plotting) and type
reduces each output by a pluggable algorithm, here its ``KM_algorithm``; the crisp output is
the centre of the KM interval, i.e. fuzzyjax's ``type_reduction="km"``.

Mapping of a fuzzyjax ``gauss_std`` model with ``R`` rules onto it:

- inputs ``z0..z{d-1}``: the standardised premise; rule ``l``'s antecedent is
  ``IT2FS_Gaussian_UncertStd([c, s + u/2, u, 1])`` per dimension, i.e. lower std ``s`` and
  upper std ``s + u`` (``s = softplus(raw_sigma) + MIN_SPREAD``, ``u = softplus(raw_uncertainty)``),
  combined by the product t-norm (eq. 2).
- pyit2fls consequents are linear in its inputs, so the polynomial regressors
  ``poly(z_std) ⊗ u_std`` are passed as extra inputs ``f0..f{K-1}`` that no antecedent uses;
  output ``j`` of rule ``l`` is ``{"const": 0, "f_k": theta[l, j, k] * y_scale[j]}``. This is
  the same model, with the feature map computed outside.
"""

from __future__ import annotations

import numpy as np
import pyit2fls

from benchmarks import numpy_reference as ref
from fuzzyjax.membership import MIN_SPREAD


def tsk_system(p: dict) -> pyit2fls.IT2TSK:
    """The IT2 TSK system of a ``gauss_std`` model (``p`` from :func:`numpy_reference.params_to_numpy`)."""
    if p["membership"] != "gauss_std":
        raise ValueError(f"membership: only gauss_std is mapped onto pyit2fls, got {p['membership']!r}")
    n_rules, d = p["centres"].shape
    n_out, k = p["theta"].shape[1:]
    sigma = np.logaddexp(0.0, p["raw_sigma"]) + MIN_SPREAD
    unc = np.logaddexp(0.0, p["raw_uncertainty"])
    tsk = pyit2fls.IT2TSK(pyit2fls.product_t_norm, pyit2fls.max_s_norm)
    tsk.algorithm = pyit2fls.KM_algorithm  # its default is EIASC
    z_names, f_names = [f"z{i}" for i in range(d)], [f"f{i}" for i in range(k)]
    for name in z_names + f_names:
        tsk.add_input_variable(name)
    for j in range(n_out):
        tsk.add_output_variable(f"y{j}")
    domain = np.linspace(-1.0, 1.0, 3)  # unused by IT2TSK.evaluate (plots only)
    for r in range(n_rules):
        antecedent = [
            (
                z_names[i],
                pyit2fls.IT2FS_Gaussian_UncertStd(
                    domain, [p["centres"][r, i], sigma[r, i] + unc[r, i] / 2, unc[r, i], 1.0]
                ),
            )
            for i in range(d)
        ]
        consequent = [
            (
                f"y{j}",
                {"const": 0.0, **dict.fromkeys(z_names, 0.0), **dict(zip(f_names, p["theta"][r, j] * p["y_scale"][j]))},
            )
            for j in range(n_out)
        ]
        tsk.add_rule(antecedent, consequent)
    return tsk


def tsk_inputs(p: dict, z: np.ndarray, u: np.ndarray) -> list[dict]:
    """One pyit2fls input dict per sample of raw ``z: (N, d)``, ``u: (N, q)``."""
    zs = (z - p["z_mean"]) / p["z_scale"]
    feats = ref.consequent_features(p, z, u)
    return [
        {**{f"z{i}": a for i, a in enumerate(zr)}, **{f"f{i}": a for i, a in enumerate(fr)}}
        for zr, fr in zip(zs.tolist(), feats.tolist())
    ]


def tsk_predict(tsk: pyit2fls.IT2TSK, inputs: list[dict]) -> np.ndarray:
    """Crisp outputs ``(N, m)``: centre of the KM interval, sample by sample."""
    outs = [tsk.evaluate(x) for x in inputs]
    return np.asarray([[o[f"y{j}"] for j in range(len(o))] for o in outs])


def km_intervals(w_lower: np.ndarray, w_upper: np.ndarray, y: np.ndarray) -> np.ndarray:
    """pyit2fls' ``KM_algorithm`` on each sample of ``(N, R)`` inputs: ``(N, 2)`` = ``[y_l, y_r]``.

    A TSK rule output is crisp, so its interval ``[y, y]`` fills both output columns.
    """
    out = [
        pyit2fls.KM_algorithm(np.stack([yr, yr, lo, hi], 1))
        for lo, hi, yr in zip(w_lower.astype(np.float64), w_upper.astype(np.float64), y.astype(np.float64))
    ]
    return np.asarray(out)
