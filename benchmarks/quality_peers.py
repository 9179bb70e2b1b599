"""The peer models of ``python -m benchmarks.quality``, each tuned by grouped cross-validation.

Every peer is a function ``(z (N, d), y (N,), groups (N,), size) -> (predict, note)`` where
``predict(z (M, d)) -> (M,)`` and ``note`` names what the search chose. Hyper-parameters are
chosen by ``GridSearchCV`` over ``GroupKFold(5)`` folds of the problem's groups, so every model
is validated on the same honest splits (whole blocks of a time series held out together).
"""

from __future__ import annotations

import os

import numpy as np

N_FOLDS = 5
ANFIS_EPOCHS = {"full": 100, "tiny": 5}
ANFIS_MIN_SAMPLES_PER_PARAM = 5  # the input cap of the ANFIS grid; see _anfis_inputs


def _search(estimator, grid, z, y, groups):
    from sklearn.model_selection import GridSearchCV, GroupKFold

    n_folds = min(N_FOLDS, len(np.unique(groups)))
    search = GridSearchCV(
        estimator, grid, cv=GroupKFold(n_folds), scoring="neg_mean_squared_error", n_jobs=os.cpu_count()
    )  # the same cores XLA uses for fuzzyjax
    search.fit(z, y, groups=groups)
    return search.best_estimator_.predict, _choice(search.best_params_, grid)


def _choice(best: dict, grid: dict) -> str:
    """``name=value`` per searched parameter; ``†`` marks a value at the end of its grid (the
    optimum may lie outside it)."""
    parts = []
    for key, value in sorted(best.items()):
        values = sorted(grid[key])
        edge = "†" if len(values) > 1 and value in (values[0], values[-1]) else ""
        shown = f"{value:.3g}" if isinstance(value, float) else str(value)
        parts.append(f"{key.rsplit('__', 1)[-1]}={shown}{edge}")
    return ", ".join(parts)


def krr(z, y, groups, size="full"):
    """Kernel ridge regression, RBF kernel, on standardised inputs and target (KernelRidge has no
    intercept). Grid: alpha 1e-10..1, gamma (0.001..3)/d (tiny: 2 x 2 points)."""
    from sklearn.compose import TransformedTargetRegressor
    from sklearn.kernel_ridge import KernelRidge
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    model = TransformedTargetRegressor(
        make_pipeline(StandardScaler(), KernelRidge(kernel="rbf")), transformer=StandardScaler()
    )
    alpha, gamma = (
        ([1e-6, 1e-2], [0.1, 1.0])
        if size == "tiny"
        else (np.logspace(-10, 0, 11), [0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0])
    )
    grid = {"regressor__kernelridge__alpha": alpha, "regressor__kernelridge__gamma": np.asarray(gamma) / z.shape[1]}
    return _search(model, grid, z, y, groups)


def gbr(z, y, groups, size="full"):
    """Gradient-boosted regression trees (squared error). Grid: 200/500/1000 trees, depth 2/3/4,
    learning rate 0.05/0.1 (tiny: 100 trees, depth 3)."""
    from sklearn.ensemble import GradientBoostingRegressor

    grid = (
        {"n_estimators": [100], "max_depth": [3], "learning_rate": [0.1]}
        if size == "tiny"
        else {"n_estimators": [200, 500, 1000], "max_depth": [2, 3, 4], "learning_rate": [0.05, 0.1]}
    )
    return _search(GradientBoostingRegressor(random_state=0), grid, z, y, groups)


def poly(z, y, groups, size="full"):
    """A global polynomial (all monomials of the standardised inputs up to degree 1, 2 or 3) with
    a ridge penalty. Grid: degree 1..3, alpha 1e-6..1e3 (tiny: degree 1..2, 2 alphas)."""
    from sklearn.linear_model import Ridge
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import PolynomialFeatures, StandardScaler

    model = make_pipeline(StandardScaler(), PolynomialFeatures(include_bias=False), StandardScaler(), Ridge())
    grid = (
        {"polynomialfeatures__degree": [1, 2], "ridge__alpha": [1e-3, 1.0]}
        if size == "tiny"
        else {"polynomialfeatures__degree": [1, 2, 3], "ridge__alpha": np.logspace(-6, 3, 10)}
    )
    return _search(model, grid, z, y, groups)


def _anfis_inputs(z, y) -> np.ndarray:
    """Columns the ANFIS grid gets: ``k`` inputs ranked by mutual information with ``y`` on the
    training data, the largest ``k`` whose 2^k rules x (k + 1) consequents leave at least
    ``ANFIS_MIN_SAMPLES_PER_PARAM`` samples per parameter (the grid is 2^d rules: 1024 for
    d = 10, far more parameters than samples)."""
    from sklearn.feature_selection import mutual_info_regression

    n, d = z.shape
    k = max([k for k in range(1, d + 1) if 2**k * (k + 1) * ANFIS_MIN_SAMPLES_PER_PARAM <= n], default=1)
    if k == d:
        return np.arange(d)
    return np.sort(np.argsort(-mutual_info_regression(z, y, random_state=0), kind="stable")[:k])


def anfis(z, y, groups, size="full"):
    """anfis-toolbox ANFIS: grid of 2 Gaussian MFs per input, Jang's hybrid learning (LS
    consequents, gradient premises), ``ANFIS_EPOCHS`` epochs, its default learning rate 0.01.
    Inputs and target are standardised first: the premise step is in data units, so the raw
    scale would set the step size. ``groups`` is unused (fixed settings, no search)."""
    del groups
    from anfis_toolbox import ANFISRegressor

    cols = _anfis_inputs(z, y)
    mean, std = z[:, cols].mean(0), z[:, cols].std(0)
    y_mean, y_std = y.mean(), y.std()
    model = ANFISRegressor(n_mfs=2, mf_type="gaussian", optimizer="hybrid", epochs=ANFIS_EPOCHS[size], random_state=0)
    model.fit((z[:, cols] - mean) / std, (y - y_mean) / y_std)

    def predict(zq):
        return np.asarray(model.predict((zq[:, cols] - mean) / std), float).ravel() * y_std + y_mean

    used = "all inputs" if len(cols) == z.shape[1] else "inputs " + ",".join(f"x{c + 1}" for c in cols)
    return predict, f"{2 ** len(cols)} rules, {used}, {ANFIS_EPOCHS[size]} epochs"


PEERS = {"anfis": anfis, "krr": krr, "gbr": gbr, "poly": poly}
LABELS = {
    "anfis": "anfis-toolbox (hybrid)",
    "krr": "KernelRidge RBF",
    "gbr": "GradientBoosting",
    "poly": "polynomial ridge",
}
