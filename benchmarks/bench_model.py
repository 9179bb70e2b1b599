"""Speed benchmarks of fuzzyjax: prediction throughput against the NumPy reference, and fit time.

What it measures (all wall time, ``time.perf_counter``):

1. ``predict`` (b-weighted, eqs. 2-4) throughput in samples/s for N samples of the paper's
   dynamics model: premise ``z = [x, v, v(k+1)]`` with n = 3 axes (d = 9), signal
   ``u = [a, v, x, 1]`` from :func:`fuzzyjax.dynamics_inputs` (q = 10), m = 3 outputs, R = 8
   rules, polynomial degree 1 (degree 2 at the two largest sizes). Parameters are random,
   built with :func:`fuzzyjax.model.init_params`. JAX: the first call (trace + compile + one
   run) is reported on its own, then the median of >= 5 calls with ``block_until_ready``; the
   inputs are on the device beforehand, so no host transfer is timed. NumPy:
   :func:`benchmarks.numpy_reference.predict_b_weighted` in float64, median of >= 3 runs,
   evaluated in chunks of ``NUMPY_CHUNK`` rows so that 10^6 samples fit in memory (the
   reference materialises ``(N, R, d)`` and ``(N, P*q)`` temporaries). The speed-up is JAX
   samples/s over NumPy samples/s; ``max_err`` is ``max |jax - numpy| / max |numpy|``.
2. ``predict_interval`` (loop-free Karnik–Mendel) the same way, against the iterative KM of
   :func:`benchmarks.numpy_reference.predict_interval_km`.
3. ``fit`` with the default :class:`fuzzyjax.FitConfig` on a synthetic 3-axis nonlinear
   spring-damper: the first call (compile included) and a second, cached call on the same data,
   with the rule count chosen by subtractive clustering and the training-set relative RMSE.

Run (from the repository root)::

    JAX_PLATFORMS=cpu python -m benchmarks.bench_model [--quick] [--sizes 1e4,1e5,1e6] [--csv out.csv]
    python -m benchmarks.bench_model --csv h100.csv      # GPU: with jax[cuda] installed

``--quick`` (sizes 1e3, 1e4, a 2000-sample fit) is the CI smoke run. JAX computes in its
default float32 (float64 with ``JAX_ENABLE_X64=1``); the NumPy reference always in float64.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import platform
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

import fuzzyjax
from benchmarks import numpy_reference as ref
from fuzzyjax.model import Scaler, init_params
from fuzzyjax.polynomial import n_monomials

N_AXES, N_OUTPUTS, N_RULES, DT = 3, 3, 8, 0.01
NUMPY_CHUNK = 100_000
FULL = dict(sizes=(10**4, 10**5, 10**6), fit_n=20_000, jax_repeats=5, numpy_repeats=3)
QUICK = dict(sizes=(10**3, 10**4), fit_n=2_000, jax_repeats=5, numpy_repeats=3)
COLUMNS = ("task", "degree", "n", "jax_first_s", "jax_median_s", "jax_samples_per_s", "numpy_median_s",
           "numpy_samples_per_s", "speedup", "max_err", "fit_first_s", "fit_second_s", "n_rules", "train_srmse")


# ----------------------------------------------------------------------------- data and model


def spring_damper(n: int, seed: int = 0):
    """``n`` samples of a 3-axis nonlinear spring-damper: ``z (n, 9)``, ``u (n, 10)``, ``y (n, 3)``.

    Positions are sums of sines (velocities their exact derivatives); the force is
    ``M a + c v + c3 v^3 + k x + k3 x^3 + M g`` per axis with ``a`` the finite difference that
    :func:`fuzzyjax.dynamics_inputs` puts into ``u``.
    """
    rng = np.random.default_rng(seed)
    t = DT * np.arange(n + 1)[:, None, None]
    amp = rng.uniform(0.02, 0.1, (1, N_AXES, 4))
    freq = 2 * np.pi * rng.uniform(0.1, 2.0, (1, N_AXES, 4))
    phase = rng.uniform(0, 2 * np.pi, (1, N_AXES, 4))
    x = (amp * np.sin(freq * t + phase)).sum(-1)
    v = (amp * freq * np.cos(freq * t + phase)).sum(-1)
    z, u = fuzzyjax.dynamics_inputs(jnp.asarray(x, jnp.float32), jnp.asarray(v, jnp.float32), DT)
    a, vk, xk = u[:, :N_AXES], u[:, N_AXES:2 * N_AXES], u[:, 2 * N_AXES:3 * N_AXES]
    gravity = jnp.asarray([0.0, 0.0, 9.81])
    y = 0.5 * (a + gravity) + 2.0 * vk + 40.0 * vk**3 + 50.0 * xk + 5e3 * xk**3
    return z, u, y


def random_params(z, u, degree: int, seed: int = 0) -> fuzzyjax.Params:
    """A random ``R = 8`` rule model whose scaler standardises ``z``, ``u`` (fixed, not fitted)."""
    rng = np.random.default_rng(seed)
    d, q = z.shape[1], u.shape[1]
    dtype = z.dtype
    scaler = Scaler(z_mean=jnp.mean(z, 0), z_scale=jnp.std(z, 0), u_scale=jnp.sqrt(jnp.mean(u**2, 0)),
                    y_scale=jnp.ones(N_OUTPUTS, dtype))
    sigma = rng.uniform(0.8, 1.6, (N_RULES, d))
    theta = rng.normal(0, 0.3, (N_RULES, N_OUTPUTS, n_monomials(d, degree) * q))
    params = init_params(jnp.asarray(rng.normal(0, 1, (N_RULES, d)), dtype), jnp.asarray(sigma, dtype),
                         jnp.asarray(0.2 * sigma, dtype), jnp.asarray(theta, dtype), scaler, degree=degree)
    return dataclasses.replace(params, raw_b=jnp.asarray(rng.normal(0, 1, params.raw_b.shape), dtype))


# ----------------------------------------------------------------------------- timing


def median_time(fn: Callable[[], object], repeats: int):
    """Median wall time of ``repeats`` calls of ``fn``, and the last call's result."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), result


def first_call_time(fn: Callable[[], object]) -> float:
    """Wall time of one call (for a fresh shape: trace, compile and run)."""
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def numpy_chunked(fn: Callable, p: dict, z: np.ndarray, u: np.ndarray):
    """``fn(p, z, u)`` on row chunks of ``NUMPY_CHUNK``; outputs (an array or a tuple) concatenated."""
    parts = [fn(p, z[i:i + NUMPY_CHUNK], u[i:i + NUMPY_CHUNK]) for i in range(0, z.shape[0], NUMPY_CHUNK)]
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate(a) for a in zip(*parts))
    return np.concatenate(parts)


def max_rel_err(got, want) -> float:
    """``max |got - want| / max |want|``; either may be an array or a tuple of equal-shape arrays."""
    got, want = np.asarray(got, np.float64), np.asarray(want, np.float64)
    return float(np.max(np.abs(got - want)) / np.max(np.abs(want)))


# ----------------------------------------------------------------------------- benchmarks


def bench_prediction(task: str, degree: int, n: int, cfg: dict) -> dict:
    """One row: JAX vs NumPy for ``task`` ("predict" or "interval") on ``n`` samples."""
    jax_fn, np_fn = {"predict": (fuzzyjax.predict, ref.predict_b_weighted),
                     "interval": (fuzzyjax.predict_interval, ref.predict_interval_km)}[task]
    z, u, _ = spring_damper(n)
    params = random_params(z, u, degree)
    z, u = jax.block_until_ready((jax.device_put(z), jax.device_put(u)))
    p_np, z_np, u_np = ref.params_to_numpy(params), np.asarray(z, np.float64), np.asarray(u, np.float64)

    def run_jax():
        return jax.block_until_ready(jax_fn(params, z, u))

    first = first_call_time(run_jax)
    jax_s, got = median_time(run_jax, cfg["jax_repeats"])
    numpy_s, want = median_time(lambda: numpy_chunked(np_fn, p_np, z_np, u_np), cfg["numpy_repeats"])
    err = max_rel_err(got, want)
    return dict(task=task, degree=degree, n=n, jax_first_s=first, jax_median_s=jax_s, jax_samples_per_s=n / jax_s,
                numpy_median_s=numpy_s, numpy_samples_per_s=n / numpy_s, speedup=numpy_s / jax_s, max_err=err)


def bench_fit(n: int) -> dict:
    """One row: two calls of :func:`fuzzyjax.fit` (default config) on the spring-damper data."""
    z, u, y = spring_damper(n, seed=1)

    def run_fit():
        return jax.block_until_ready(fuzzyjax.fit(z, y, u, key=0))

    first = first_call_time(run_fit)
    start = time.perf_counter()
    params = run_fit()
    second = time.perf_counter() - start
    resid = fuzzyjax.predict(params, z, u) - y
    srmse = float(jnp.sqrt(jnp.mean(resid**2)) / jnp.sqrt(jnp.mean((y - y.mean(0)) ** 2)))
    return dict(task="fit", degree=1, n=n, fit_first_s=first, fit_second_s=second, n_rules=params.n_rules,
                train_srmse=srmse)


# ----------------------------------------------------------------------------- output


def header(cfg: dict) -> str:
    return "\n".join([
        "fuzzyjax benchmark: predict / predict_interval throughput vs NumPy reference, and fit time",
        f"fuzzyjax {fuzzyjax.__version__}  jax {jax.__version__}  numpy {np.__version__}  "
        f"python {platform.python_version()}  {platform.machine()}",
        f"backend {jax.default_backend()}  devices {jax.devices()}  host cpus {os.cpu_count()}  "
        f"load avg {os.getloadavg()[0]:.1f} (other work on the host inflates the timings)",
        f"model: d={3 * N_AXES} q={3 * N_AXES + 1} m={N_OUTPUTS} R={N_RULES}; JAX {jnp.result_type(float)}, "
        f"NumPy float64 in chunks of {NUMPY_CHUNK} rows; medians of {cfg['jax_repeats']} (JAX) / "
        f"{cfg['numpy_repeats']} (NumPy) runs",
    ])


TABLE_HEADER = (f"{'task':<9}{'deg':>4}{'N':>10}{'jax 1st s':>11}{'jax s':>10}{'jax samp/s':>12}"
                f"{'numpy s':>10}{'numpy samp/s':>14}{'speedup':>9}{'max_err':>10}")


def prediction_line(r: dict) -> str:
    return (f"{r['task']:<9}{r['degree']:>4}{r['n']:>10.0e}{r['jax_first_s']:>11.3f}{r['jax_median_s']:>10.4f}"
            f"{r['jax_samples_per_s']:>12.3e}{r['numpy_median_s']:>10.4f}{r['numpy_samples_per_s']:>14.3e}"
            f"{r['speedup']:>8.1f}x{r['max_err']:>10.1e}")


def fit_table(row: dict) -> str:
    return (f"fit (default FitConfig, N={row['n']}): first call {row['fit_first_s']:.2f} s (compile included), "
            f"second call {row['fit_second_s']:.2f} s, {row['n_rules']} rules, train SRMSE {row['train_srmse']:.3f}")


def write_csv(path: str, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, restval="")
        writer.writeheader()
        writer.writerows(rows)


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes and fit (CI smoke run, < 1 min on CPU)")
    parser.add_argument("--sizes", type=lambda s: tuple(int(float(x)) for x in s.split(",")),
                        help="comma-separated sample counts, e.g. 1e4,1e5,1e6")
    parser.add_argument("--csv", help="also write the results to this CSV file")
    return parser.parse_args(argv)


def main(argv=None) -> list[dict]:
    """Run the benchmarks, print the tables; returns the result rows."""
    args = parse_args(argv)
    cfg = dict(QUICK if args.quick else FULL)
    if args.sizes:
        cfg["sizes"] = args.sizes
    print(header(cfg), flush=True)
    sizes = sorted(cfg["sizes"])
    cases = [(d, n) for n in sizes for d in (1, 2) if d == 1 or n in sizes[-2:]]
    print(TABLE_HEADER, flush=True)
    rows = []
    for task in ("predict", "interval"):
        for degree, n in cases:
            rows.append(bench_prediction(task, degree, n, cfg))
            print(prediction_line(rows[-1]), flush=True)
    rows.append(bench_fit(cfg["fit_n"]))
    print(fit_table(rows[-1]), flush=True)
    if args.csv:
        write_csv(args.csv, rows)
    return rows


if __name__ == "__main__":
    main()
