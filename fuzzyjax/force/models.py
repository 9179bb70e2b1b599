"""The comparison models of the force experiment, all as configurations of one fuzzy model.

Every model shares the premise ``z = [x, v, v(k+1)]`` and the signal vector ``u = [a, v, x, 1]``
of :func:`fuzzyjax.dynamics_inputs` (``a = (v(k+1) - v(k)) / dT``) and the same
:func:`fuzzyjax.fit_rules` / ``predict`` path: ``lkv``, linear Kelvin–Voigt ``F = K x + C v + f``
with full ``n x n`` matrices ``K, C`` by plain least squares (one rule, degree 0, ``u = [v, x, 1]``);
``ts``, type-1 Takagi–Sugeno with consequents ``F = M_l a + C_l v + K_l x + f_l`` (constant matrices
per rule); ``pfmb``, the same with every matrix element a polynomial in ``z`` (the paper's model
without the type-2 interval); ``it2pfmbl``, the full IT2 model (LS initialisation + fine-tuning);
``it2pfmbl_ls``, the same after the LS initialisation only.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fuzzyjax.config import FitConfig
from fuzzyjax.families import FAMILIES, family_config

MODEL_NAMES = FAMILIES
_SIGNAL_BLOCKS = ("accel", "velocity", "position", "const")


@dataclasses.dataclass(frozen=True)
class ModelSpec:
    """A named model: its fit configuration and which blocks of ``u`` it uses."""

    name: str
    config: FitConfig
    signal: tuple[str, ...] = _SIGNAL_BLOCKS

    def columns(self, n: int) -> np.ndarray:
        """Indices into the dynamics signal ``u: (N, 3n+1)`` for a system with ``n`` axes."""
        start = {"accel": 0, "velocity": n, "position": 2 * n, "const": 3 * n}
        size = {"accel": n, "velocity": n, "position": n, "const": 1}
        return np.concatenate([np.arange(start[b], start[b] + size[b]) for b in self.signal])

    def signal_of(self, u):
        """The blocks of the dynamics signal ``u: (..., 3n+1)`` that this model uses."""
        return np.asarray(u)[..., self.columns((np.shape(u)[-1] - 1) // 3)]


def model_spec(name: str, base: FitConfig) -> ModelSpec:
    """The spec of model ``name`` (see :data:`MODEL_NAMES`): the family's config derived from the
    IT2 config ``base`` (:func:`fuzzyjax.families.family_config`) and its signal blocks (the
    linear model has no mass term)."""
    signal = ("velocity", "position", "const") if name == "lkv" else _SIGNAL_BLOCKS
    return ModelSpec(name, family_config(name, base), signal=signal)


def kelvin_voigt_coefficients(params, n: int):
    """``(K (m, n), C (m, n), f (m,))`` of a fitted ``lkv`` model, in physical units."""
    if params.n_rules != 1 or params.degree != 0 or params.n_signal != 2 * n + 1:
        raise ValueError("params: not an lkv model (1 rule, degree 0, u = [v, x, 1])")
    s = params.scaler
    coef = np.asarray(params.theta[0]) * np.asarray(s.y_scale)[:, None] / np.asarray(s.u_scale)[None, :]
    return coef[:, n : 2 * n], coef[:, :n], coef[:, 2 * n]
