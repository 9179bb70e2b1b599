"""The model families compared in the paper, all as configurations of one fuzzy model.

``lkv``: linear Kelvin–Voigt, one rule of degree 0 fitted by plain least squares; ``ts``: type-1
Takagi–Sugeno, constant consequent matrices per rule; ``pfmb``: type-1 polynomial fuzzy model, every
matrix element a polynomial in ``z``; ``it2pfmbl``: the IT2 polynomial model (LS initialisation +
fine-tuning); ``it2pfmbl_ls``: the same after the LS initialisation only.
"""

from __future__ import annotations

import dataclasses

from fuzzyjax.config import FinetuneConfig, FitConfig, LstsqConfig

FAMILIES = ("lkv", "ts", "pfmb", "it2pfmbl", "it2pfmbl_ls")


def family_config(name: str, base: FitConfig) -> FitConfig:
    """The config of family ``name`` derived from the IT2 config ``base``.

    The fuzzy baselines keep ``base``'s clustering, LS and fine-tuning settings, so that a
    comparison isolates what each family adds (polynomial consequents, the type-2 interval).
    """
    rep = dataclasses.replace
    if name == "lkv":
        return rep(
            base,
            clustering=rep(base.clustering, n_rules=1),
            model=rep(base.model, membership="gauss", degree=0),
            lstsq=LstsqConfig(huber_delta=None, ridge=base.lstsq.ridge),
            finetune=FinetuneConfig(epochs=0),
        )
    if name == "ts":
        return rep(base, model=rep(base.model, membership="gauss", degree=0))
    if name == "pfmb":
        return rep(base, model=rep(base.model, membership="gauss"))
    if name == "it2pfmbl":
        return base
    if name == "it2pfmbl_ls":
        return rep(base, finetune=rep(base.finetune, epochs=0))
    raise ValueError(f"model: unknown {name!r}; allowed: {FAMILIES}")
