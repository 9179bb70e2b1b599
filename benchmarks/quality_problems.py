"""The four regression problems of ``python -m benchmarks.quality``.

Each problem is a function ``(seed=0, size="full") -> Problem``: float64 NumPy arrays
``z_train (N, d)``, ``y_train (N,)``, ``z_test (M, d)``, ``y_test (M,)`` and ``groups_train (N,)``
(integer labels; grouped cross-validation keeps each label in one fold, so correlated neighbours
of a time series never sit on both sides of a split). The same seed gives the same arrays.
``size="tiny"`` shrinks the samples for the smoke test only; its numbers are not comparable.

| problem | d | train / test (full) | published reference |
|---|---|---|---|
| Mackey–Glass, Jang's protocol | 4 | 500 / 500 | NDEI 0.007: ANFIS, 16 rules (Jang 1993) |
| Narendra–Parthasarathy plant | 3 | 1000 / 500 | none quoted (results shown as plots) |
| Friedman #1, 10 inputs | 10 | 1000 / 2000 | none quoted (different protocol) |
| diabetes (scikit-learn) | 10 | 309 / 133 | none quoted (no fixed split) |

The metric of every problem is NRMSE = test RMSE / std(y_test) (for Mackey–Glass: NDEI).
"""

from __future__ import annotations

import dataclasses

import numpy as np

BLOCK = 50  # samples per group of a time series: several times the inputs' time span


@dataclasses.dataclass(frozen=True)
class Problem:
    name: str
    z_train: np.ndarray
    y_train: np.ndarray
    z_test: np.ndarray
    y_test: np.ndarray
    groups_train: np.ndarray
    reference: str  # who published what, or why no number is quoted
    reference_nrmse: float | None = None  # the published test NRMSE, where one is quoted

    def arrays(self):
        """``(z_train, y_train, z_test, y_test, groups_train)``."""
        return self.z_train, self.y_train, self.z_test, self.y_test, self.groups_train


def _blocks(n: int) -> np.ndarray:
    return np.arange(n) // BLOCK


def mackey_glass_series(t_end: int, dt: float = 0.1, tau: float = 17.0, x0: float = 1.2) -> np.ndarray:
    """x(t) at t = 0, 1, ..., t_end ``(t_end + 1,)`` of dx/dt = 0.2 x(t-τ)/(1 + x(t-τ)^10) - 0.1 x(t).

    x(0) = x0 and x = 0 for t < 0. Classical RK4 at step ``dt``; the delayed value at the half
    steps falls between grid points and is linearly interpolated (τ/dt must be an integer).
    """
    lag = round(tau / dt)
    per_unit = round(1 / dt)
    if abs(lag * dt - tau) > 1e-9 or abs(per_unit * dt - 1) > 1e-9:
        raise ValueError(f"dt: tau/dt and 1/dt must be integers, got dt={dt}, tau={tau}")
    n = t_end * per_unit
    x = np.zeros(n + 1)
    x[0] = x0

    def delayed(i: float) -> float:  # x at grid index i - lag (i may be a half index)
        j = i - lag
        if j < 0:
            return 0.0
        lo = int(j)
        return x[lo] if lo == j else 0.5 * (x[lo] + x[lo + 1])

    def rhs(xt: float, xd: float) -> float:
        return 0.2 * xd / (1.0 + xd**10) - 0.1 * xt

    for i in range(n):
        d0, dh, d1 = delayed(i), delayed(i + 0.5), delayed(i + 1)
        k1 = rhs(x[i], d0)
        k2 = rhs(x[i] + 0.5 * dt * k1, dh)
        k3 = rhs(x[i] + 0.5 * dt * k2, dh)
        k4 = rhs(x[i] + dt * k3, d1)
        x[i + 1] = x[i] + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[::per_unit]


def mackey_glass(seed: int = 0, size: str = "full") -> Problem:
    """Jang (1993)'s Mackey–Glass protocol: for t = 118..1117, [x(t-18), x(t-12), x(t-6), x(t)]
    -> x(t+6); the first 500 pairs train, the last 500 test. Published: ANFIS with 16 rules,
    NDEI 0.007 (Jang 1993, IEEE Trans. SMC 23(3)). Noise-free and deterministic (``seed`` unused);
    ``tiny`` keeps every other training pair. Groups: blocks of 50 consecutive pairs."""
    del seed
    x = mackey_glass_series(1123)
    t = np.arange(118, 1118)
    z = np.stack([x[t - 18], x[t - 12], x[t - 6], x[t]], axis=1)
    y = x[t + 6]
    step = 2 if size == "tiny" else 1
    z_tr, y_tr = z[:500:step], y[:500:step]
    return Problem(
        "Mackey–Glass",
        z_tr,
        y_tr,
        z[500:],
        y[500:],
        _blocks(500)[::step],
        "ANFIS, 16 rules, bell MFs, hybrid learning (Jang 1993)",
        0.007,
    )


def narendra_plant(u: np.ndarray) -> np.ndarray:
    """y(k) for k = 0..K ``(K + 1,)`` of y(k+1) = y(k) y(k-1) (y(k) + 2.5) / (1 + y(k)^2 + y(k-1)^2)
    + u(k), from y(0) = y(-1) = 0, driven by ``u (K,)``."""
    y = np.zeros(len(u) + 1)
    prev = 0.0
    for k, uk in enumerate(u):
        y[k + 1] = y[k] * prev * (y[k] + 2.5) / (1 + y[k] ** 2 + prev**2) + uk
        prev = y[k]
    return y


def _narendra_pairs(u: np.ndarray):
    # one-step-ahead (series-parallel) pairs [y(k), y(k-1), u(k)] -> y(k+1), k >= 1
    y = narendra_plant(u)
    k = np.arange(1, len(u))
    return np.stack([y[k], y[k - 1], u[k]], axis=1), y[k + 1]


def narendra(seed: int = 0, size: str = "full") -> Problem:
    """Narendra & Parthasarathy (1990, IEEE Trans. Neural Networks 1(1)), example 2: the plant of
    :func:`narendra_plant`, identified one step ahead from [y(k), y(k-1), u(k)] -> y(k+1).

    Training: u uniform in [-2, 2] (seeded), 1001 steps -> 1000 pairs (tiny: 300). Test: a fresh
    run from rest with u(k) = sin(2πk/25), 501 steps -> 500 pairs. The paper trains on-line over
    a long random-input run and shows the test response as plots; no error number is quoted here.
    Groups: blocks of 50 consecutive pairs.
    """
    n = 300 if size == "tiny" else 1000
    rng = np.random.default_rng(seed)
    z_tr, y_tr = _narendra_pairs(rng.uniform(-2.0, 2.0, n + 1))
    z_te, y_te = _narendra_pairs(np.sin(2 * np.pi * np.arange(501) / 25))
    return Problem("Narendra plant", z_tr, y_tr, z_te, y_te, _blocks(n), "none quoted (the paper shows plots)")


def friedman1(seed: int = 0, size: str = "full") -> Problem:
    """Friedman #1 (Friedman 1991) by ``sklearn.datasets.make_friedman1``: 10 inputs uniform in
    [0, 1], of which x1..x5 enter y = 10 sin(π x1 x2) + 20 (x3 - 0.5)^2 + 10 x4 + 5 x5 + ε,
    ε ~ N(0, 1). 1000 train / 2000 test (tiny: 300 / 500). The noise alone gives NRMSE about
    1/std(y) ≈ 0.2. Published numbers (Friedman 1991; Breiman 1996) use 200 training samples:
    none quoted. Groups: each sample its own (iid)."""
    from sklearn.datasets import make_friedman1

    n_train, n_test = (300, 500) if size == "tiny" else (1000, 2000)
    z, y = make_friedman1(n_samples=n_train + n_test, n_features=10, noise=1.0, random_state=seed)
    return Problem(
        "Friedman #1",
        z[:n_train],
        y[:n_train],
        z[n_train:],
        y[n_train:],
        np.arange(n_train),
        "none quoted (published runs train on 200)",
    )


def diabetes(seed: int = 0, size: str = "full") -> Problem:
    """scikit-learn's diabetes data (Efron et al. 2004; 442 patients, 10 inputs, disease
    progression after one year). A seeded 70/30 split; inputs standardised with the training
    part's mean and std. Published work uses other splits or in-sample fits: none quoted.
    ``tiny`` is the full set (it is small). Groups: each sample its own (iid)."""
    del size
    from sklearn.datasets import load_diabetes

    z, y = load_diabetes(return_X_y=True, scaled=False)
    order = np.random.default_rng(seed).permutation(len(y))
    n_train = round(0.7 * len(y))
    tr, te = order[:n_train], order[n_train:]
    mean, std = z[tr].mean(0), z[tr].std(0)
    return Problem(
        "diabetes",
        (z[tr] - mean) / std,
        y[tr].astype(float),
        (z[te] - mean) / std,
        y[te].astype(float),
        np.arange(n_train),
        "none quoted (no standard split)",
    )


PROBLEMS = {"mackey_glass": mackey_glass, "narendra": narendra, "friedman1": friedman1, "diabetes": diabetes}
