"""The problems the defaults of :class:`fuzzyjax.FitConfig` were chosen on (README, "Defaults").

    python -m benchmarks.tune_defaults

Four problems, 2000 training / 1000 test samples, 2 % output noise; prints the test NRMSE
against the noise-free target, the rule count and the fit time for a small grid of settings.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

import fuzzyjax
from fuzzyjax import ClusteringConfig, FinetuneConfig, FitConfig, ModelConfig


def problems(rng):
    def sincos(n):
        x = rng.uniform(-3, 3, (n, 2))
        return x, np.sin(x[:, 0]) * np.cos(x[:, 1]), None

    def one_d(n):
        x = rng.uniform(-2, 2, (n, 1))
        return x, np.sin(2 * x[:, 0]) + 0.3 * x[:, 0] ** 2, None

    def friedman(n):
        x = rng.uniform(0, 1, (n, 5))
        return x, 10 * np.sin(np.pi * x[:, 0] * x[:, 1]) + 20 * (x[:, 2] - 0.5) ** 2 + 10 * x[:, 3] + 5 * x[:, 4], None

    def spring_damper(n):
        t = np.arange(n) * 0.01
        x = 0.5 * np.sin(1.3 * t) + 0.3 * np.sin(3.1 * t + 1) + 0.2 * np.sin(0.7 * t + 2)
        v = np.gradient(x, 0.01)
        z, u = (np.asarray(a) for a in fuzzyjax.dynamics_inputs(x[:, None], v[:, None], 0.01))
        a, vv, xx = u[:, 0], u[:, 1], u[:, 2]
        return z, 0.5 * a + (0.3 + 2 * xx**2) * vv + 4 * xx + 8 * xx**3, u

    return {"sincos": sincos, "1d": one_d, "friedman": friedman, "spring_damper": spring_damper}


def main() -> None:
    warnings.simplefilter("ignore")
    rng = np.random.default_rng(0)
    data = {}
    for name, make in problems(rng).items():
        z, y, u = make(3000)
        idx = rng.permutation(len(y))
        data[name] = (z, y + 0.02 * y.std() * rng.normal(size=y.shape), y, u, idx[:2000], idx[2000:])
    grid = [
        dict(radius=r, degree=d, epochs=e, lr=lr)
        for r in (0.3, 0.5)
        for d in (1, 2)
        for e in (300, 1000)
        for lr in (3e-3, 1e-2)
    ]
    for g in grid:
        cfg = FitConfig(
            clustering=ClusteringConfig(radius=g["radius"]),
            model=ModelConfig(degree=g["degree"]),
            finetune=FinetuneConfig(epochs=g["epochs"], learning_rate=g["lr"]),
        )
        cells = []
        for name, (z, noisy, y, u, tr, te) in data.items():
            t0 = time.perf_counter()
            p = fuzzyjax.fit(z[tr], noisy[tr], None if u is None else u[tr], config=cfg, key=0)
            pred = np.asarray(fuzzyjax.predict(p, z[te], None if u is None else u[te]))[:, 0]
            nrmse = np.sqrt(np.mean((pred - y[te]) ** 2)) / y[te].std()
            cells.append(f"{name} {nrmse:.3f} ({p.n_rules} rules, {time.perf_counter() - t0:.1f} s)")
        print(g, " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
