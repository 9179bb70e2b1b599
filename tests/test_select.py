"""Grouped validation and cross-validated selection (fuzzyjax.select, fit(groups=...))."""

import numpy as np
import pytest

import fuzzyjax
from fuzzyjax import FinetuneConfig, FitConfig, LstsqConfig, SelectConfig
from fuzzyjax.select import group_kfold, held_out_groups


def _two_regimes(n_groups=24, per=20, noise=0.05, seed=0):
    """A 1-D target made of two linear regimes on separated clusters: exactly 2 rules of degree 1."""
    rng = np.random.default_rng(seed)
    centre = np.where(np.arange(n_groups) % 2 == 0, -2.0, 2.0)
    z = (centre[:, None] + 0.4 * rng.normal(size=(n_groups, per))).reshape(-1, 1)
    y = np.where(z[:, 0] < 0, 1.0 + 2.0 * z[:, 0], -3.0 + 0.5 * z[:, 0]) + noise * rng.normal(size=len(z))
    return z, y, np.repeat(np.arange(n_groups), per)


def test_group_kfold_matches_scikit_learn_semantics():
    rng = np.random.default_rng(1)
    codes = np.repeat(np.arange(9), rng.integers(1, 20, 9))
    fold = group_kfold(codes, np.ones(len(codes)), 3, seed=0)
    for g in range(9):  # a group never straddles folds
        assert len(set(fold[codes == g])) == 1
    sizes = np.bincount(fold)
    # largest-first to the lightest fold: no fold exceeds another by more than the largest group
    assert sizes.max() - sizes.min() <= np.bincount(codes).max()
    from sklearn.model_selection import GroupKFold  # the reference balance on distinct sizes

    codes = np.repeat(np.arange(6), [30, 20, 15, 10, 8, 2])
    fold = group_kfold(codes, np.ones(len(codes)), 3, seed=0)
    ref = [np.sort(np.bincount(codes[test]).nonzero()[0]) for _, test in GroupKFold(3).split(codes, groups=codes)]
    mine = [np.sort(np.unique(codes[fold == f])) for f in range(3)]
    assert sorted(map(tuple, ref)) == sorted(map(tuple, mine))


def test_held_out_groups_are_whole_groups_and_leave_some_for_training():
    codes = np.repeat(np.arange(10), 7)
    held = held_out_groups(codes, np.ones(70), 0.2, seed=3)
    assert held.sum() == 14 and len(set(codes[held])) == 2
    assert held_out_groups(codes[:14], np.ones(14), 0.9, seed=0).sum() == 7  # at most G - 1 groups


def test_selection_never_reads_a_held_out_group():
    """Poisoning the targets of one group leaves the fit that held it out bit for bit unchanged
    (its out-of-fold predictions), while every fit that trained on it moves."""
    z, y, groups = _two_regimes()
    sel = SelectConfig(folds=4, degrees=(1,), n_rules=(2,), ridges=(1e-6, 1e-2))
    cfg = FitConfig(select=sel, finetune=FinetuneConfig(epochs=10, val_fraction=0.25))
    poisoned = y.copy()
    poisoned[groups == 5] += 100.0
    runs = [
        fuzzyjax.fit(z, target, config=cfg, groups=groups, key=0, return_info=True)[1].selection
        for target in (y, poisoned)
    ]
    np.testing.assert_array_equal(runs[0].folds, runs[1].folds)
    own = runs[0].folds == runs[0].folds[groups == 5][0]
    np.testing.assert_array_equal(runs[0].out_of_fold[:, own], runs[1].out_of_fold[:, own])
    assert np.all(np.abs(runs[0].out_of_fold[:, ~own] - runs[1].out_of_fold[:, ~own]).max(axis=(1, 2)) > 1e-3)
    # and the poisoned fold's score reflects the poison (it is scored on the poisoned targets)
    f = int(runs[0].folds[groups == 5][0])
    assert all(b["fold_mse"][f] > 100 * a["fold_mse"][f] for a, b in zip(runs[0].candidates, runs[1].candidates))


def test_selection_recovers_degree_and_rule_count():
    z, y, groups = _two_regimes(n_groups=20, per=15)
    sel = SelectConfig(folds=5, degrees=(0, 1), n_rules=(1, 2), ridges=(1e-6,))
    cfg = FitConfig(select=sel, lstsq=LstsqConfig(huber_delta=None), finetune=FinetuneConfig(epochs=0))
    params, info = fuzzyjax.fit(z, y, config=cfg, groups=groups, key=0, return_info=True)
    assert (info.selection.chosen["degree"], info.selection.chosen["n_rules"]) == (1, 2)
    assert params.n_rules == 2 and params.degree == 1
    assert len(info.selection.candidates) == 4
    best = min(c["cv_mse"] for c in info.selection.candidates)
    assert best < 0.01 and all(c["cv_mse"] > 10 * best for c in info.selection.candidates if c["cv_mse"] != best)


@pytest.mark.slow
def test_candidate_epochs_are_read_off_fits_that_a_separate_fit_reproduces():
    """The selection scores training lengths from one fit read off at each epoch: every read-off
    equals a separate fit_rules run for exactly that many epochs (so the refit of the winner is
    the procedure the CV scored), and the refit trains on all the data (no hold-out)."""
    import jax
    import jax.numpy as jnp

    from fuzzyjax.fit import Penalty, fit_rules, initial_centres
    from fuzzyjax.select import _fold_predictions, _structure_config

    z, y, groups = _two_regimes(n_groups=8, per=10)
    base = FitConfig(
        select=SelectConfig(folds=2, n_rules=(2,), ridges=(1e-6, 1e-2), epochs=(0, 4, 12)),
        finetune=FinetuneConfig(epochs=12),
    )
    s = {"membership": "gauss_std", "degree": 1, "n_rules": 2}
    z32, y32 = jnp.asarray(z, jnp.float32), jnp.asarray(y[:, None], jnp.float32)
    u = jnp.ones((len(z), 1), jnp.float32)
    tw = jnp.asarray(np.stack([groups % 2 == f for f in (0, 1)]), jnp.float32)
    keys = jax.random.split(jax.random.key(3), 2)
    ridge, dp = jnp.asarray([1e-6, 1e-2], jnp.float32), jnp.zeros(2, jnp.float32)
    centres0 = initial_centres(z32, jnp.ones(len(z)), _structure_config(base, s, 12), jax.random.key(0))
    staged = _fold_predictions(z32, y32, u, tw, centres0, keys, ridge, dp, _structure_config(base, s, 12), (0, 4, 12))
    for e_i, e in enumerate((0, 4, 12)):
        for f in range(2):
            for j in range(2):
                params, _ = fit_rules(
                    z32,
                    y32,
                    u,
                    tw[f],
                    jnp.zeros(len(z)),
                    centres0,
                    keys[f],
                    _structure_config(base, s, e),
                    penalty=Penalty(ridge[j], dp[j]),
                )
                np.testing.assert_allclose(staged[e_i, f, j], fuzzyjax.predict(params, z), rtol=1e-5, atol=1e-5)
    assert not np.allclose(staged[0], staged[2], atol=1e-3)  # training moved the fits
    _, info = fuzzyjax.fit(z, y, config=base, groups=groups, key=0, return_info=True)
    chosen = info.selection.config.finetune
    assert chosen.epochs == info.selection.chosen["epochs"] and chosen.val_fraction == 0
    assert {c["epochs"] for c in info.selection.candidates} == {0, 4, 12}


@pytest.mark.slow
def test_selection_recovers_the_ridge_where_overfitting_matters():
    """Few noisy samples, a degree-3 model: a large ridge beats a tiny one in CV."""
    rng = np.random.default_rng(2)
    z = rng.uniform(-1, 1, (40, 3))
    y = z[:, 0] + rng.normal(scale=0.5, size=40)
    sel = SelectConfig(folds=5, degrees=(3,), n_rules=(1,), ridges=(1e-9, 1.0))
    cfg = FitConfig(select=sel, lstsq=LstsqConfig(huber_delta=None), finetune=FinetuneConfig(epochs=0))
    _, info = fuzzyjax.fit(z, y, config=cfg, key=0, return_info=True)
    assert info.selection.chosen["ridge"] == 1.0


@pytest.mark.parametrize(
    "groups, folds, message",
    [
        (np.arange(10), 5, r"groups: must have shape \(480,\)"),
        (np.zeros(480), 5, "at least 2 groups"),
        (np.arange(480) // 160, 5, "select.folds: 5 folds need at least as many groups, got 3"),
    ],
)
def test_selection_input_errors(groups, folds, message):
    z, y, _ = _two_regimes()
    cfg = FitConfig(select=SelectConfig(folds=folds, degrees=(1,), n_rules=(2,)), finetune=FinetuneConfig(epochs=0))
    with pytest.raises(ValueError, match=message):
        fuzzyjax.fit(z, y, config=cfg, groups=groups)


def test_grouped_fit_refuses_a_single_group_and_val_weights_with_groups():
    z, y, groups = _two_regimes()
    with pytest.raises(ValueError, match="at least 2 groups"):
        fuzzyjax.fit(z, y, groups=np.zeros(len(y)), config=FitConfig(finetune=FinetuneConfig(epochs=2)))
    with pytest.raises(ValueError, match="groups: give either groups"):
        fuzzyjax.fit(z, y, groups=groups, val_weights=np.ones(len(y)))
