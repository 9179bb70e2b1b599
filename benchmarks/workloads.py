"""The benchmark workloads; each yields result rows (dicts over :data:`benchmarks.table.COLUMNS`).

inference  ``fuzzyjax.predict`` (b-weighted, eqs. 2-4) on N samples of the paper's dynamics model
           (d = 9, q = 10, m = 3) against :mod:`benchmarks.numpy_reference` (float64); throughput in
           samples·rules/s.
km         Karnik–Mendel: ``variant=type_reduction`` is :func:`fuzzyjax.type_reduction.karnik_mendel` alone
           on random firing intervals, against pyit2fls' ``KM_algorithm`` per sample and the
           iterative NumPy KM; ``variant=model`` is a whole IT2 model with ``type_reduction="km"``
           against the NumPy model and pyit2fls' IT2 TSK (same memberships, rules, consequents).
           pyit2fls runs sample by sample in Python, so it is timed on a subset and scaled to N.
lstsq      LS initialisation of the consequents (:func:`fuzzyjax.lstsq.fit_rule_coefficients`,
           local and global, the default Huber-IRLS settings) for 6 rules, degree 1, at the paper's
           size (150 trials × 199 samples) and multiples of it.
epoch      one full-batch Adam fine-tuning epoch (:func:`fuzzyjax.train.run_epochs`, default
           :class:`fuzzyjax.FinetuneConfig`) at the same sizes.

The few-shot sweep, the simulator and the fit are in :mod:`benchmarks.end_to_end`. JAX runs in
its default float32; every program here is compiled ahead of time, so the compilation is reported
on its own.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Iterator

import jax
import jax.numpy as jnp
import numpy as np

import fuzzyjax
from benchmarks import numpy_reference as ref
from benchmarks import problems
from benchmarks.measure import (
    PeakMemory,
    compile_aot,
    program_bytes,
    repeat,
    specs,
    too_big,
)
from benchmarks.table import new_row, set_target
from fuzzyjax import lstsq
from fuzzyjax.config import FinetuneConfig, LstsqConfig
from fuzzyjax.model import normalized_firing_one
from fuzzyjax.polynomial import consequent_features, n_monomials
from fuzzyjax.train import Batch, init_state, run_epochs
from fuzzyjax.type_reduction import karnik_mendel

PAPER_TRIALS = 150
LS_RULES = 6  # configs/fewshot.yaml: the sweep's fixed rule count

_M = 10**6
SIZES = {
    # (N, rules, degree) for inference; km: N × rules; trial counts; sweep / sim scale; fit: training
    # samples and an epoch cap (None: the configs' own)
    "tiny": {
        "inference": [(1000, 4, 0), (1000, 4, 1)],
        "km_n": [1000],
        "km_rules": [4],
        "km_model_n": [1000],
        "pyit2fls_n": (20, 5),
        "numpy_max_n": _M,
        "trials": [3],
        "sweep": "tiny",
        "sim_trials": [3],
        "hybrid": [(500, 3)],  # (samples, epochs) of the anfis-toolbox peer
        "fit": {"n": 300, "epochs": 20},
        "compile": (200, ["ts"]),
        "runs": 3,
        "budget_s": 10.0,
    },
    "small": {
        "inference": [(n, 16, 1) for n in (10**3, 10**4, 10**5)]
        + [(10**5, r, 1) for r in (4, 64)]
        + [(10**5, 16, d) for d in (0, 2, 3)],
        "km_n": [10**5],
        "km_rules": [4, 16, 64],
        "km_model_n": [10**5],
        "pyit2fls_n": (200, 20),
        "numpy_max_n": _M,
        "trials": [PAPER_TRIALS],
        "sweep": "small",
        "sim_trials": [150],
        "hybrid": [(500, 50)],
        "fit": {"n": 2000, "epochs": None},
        "compile": (2000, ["ts", "pfmb", "it2pfmbl"]),
        "runs": 3,
        "budget_s": 60.0,
    },
    "full": {
        "inference": [(n, 16, 1) for n in (10**3, 10**4, 10**5, 10**6, 10**7)]
        + [(_M, r, 1) for r in (4, 64)]
        + [(_M, 16, d) for d in (0, 2, 3)],
        "km_n": [_M, 10 * _M],
        "km_rules": [4, 16, 64],
        "km_model_n": [_M],
        "pyit2fls_n": (500, 50),
        "numpy_max_n": _M,
        "trials": [PAPER_TRIALS, 10 * PAPER_TRIALS, 100 * PAPER_TRIALS],
        "sweep": "full",
        "sim_trials": [150, 1024, 8192, 16384],
        "hybrid": [(500, 100), (50_000, 5)],
        "fit": {"n": 20_000, "epochs": None},
        "compile": (2000, ["lkv_paper", "ts", "pfmb", "t1_tuned", "it2pfmbl"]),
        "runs": 5,
        "budget_s": 30.0,
    },
}


def _rel_err(got, want) -> float:
    got, want = np.asarray(got, np.float64), np.asarray(want, np.float64)
    return float(np.max(np.abs(got - want)) / np.max(np.abs(want)))


def _numpy_chunked(fn: Callable, rows_per_chunk: int, *arrays):
    """``fn(*chunks)`` over row chunks (the reference materialises per-sample temporaries);
    outputs (an array or a tuple of arrays) concatenated."""
    n = arrays[0].shape[0]
    parts = [fn(*(a[i : i + rows_per_chunk] for a in arrays)) for i in range(0, n, rows_per_chunk)]
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate(a) for a in zip(*parts))
    return np.concatenate(parts)


def _numpy_chunk(params: fuzzyjax.Params) -> int:
    # ~ 32 M float64 per temporary: the (n, R, d) memberships, (n, P, d) powers, (n, P*q) features
    p = n_monomials(params.n_premise, params.degree)
    return max(1000, 2**25 // max(params.n_rules * params.n_premise, p * params.n_premise, p * params.n_signal))


def _model_row(
    workload: str,
    variant: str,
    n: int,
    rules: int,
    degree: int,
    size: dict,
    *,
    type_reduction: str,
    numpy_fn: Callable,
    pyit2fls_n: int = 0,
) -> dict:
    """One model-evaluation row: ``fuzzyjax.predict`` vs the NumPy model (and pyit2fls' TSK)."""
    z0, u0, _ = problems.spring_damper(min(n, 10_000))
    params = dataclasses.replace(problems.random_params(z0, u0, rules, degree), type_reduction=type_reduction)
    z_spec = jax.ShapeDtypeStruct((n, z0.shape[1]), z0.dtype)
    u_spec = jax.ShapeDtypeStruct((n, u0.shape[1]), u0.dtype)
    compiled, compile_s = compile_aot(fuzzyjax.predict, specs(params), z_spec, u_spec)
    row = new_row(
        workload,
        variant,
        n=n,
        rules=rules,
        degree=degree,
        compile_s=compile_s,
        xla_mem_mb=round((program_bytes(compiled) or 0) / 2**20),
    )
    if note := too_big(compiled):
        return {**row, "note": note}
    with PeakMemory() as mem:
        z, u, _ = problems.spring_damper(n)
        wall_s, runs, got = repeat(lambda: compiled(params, z, u), size["runs"], size["budget_s"])
    row.update(wall_s=wall_s, runs=runs, peak_mem_mb=mem.mb, throughput=n * rules / wall_s, unit="samples*rules/s")
    p_np = ref.params_to_numpy(params)
    z_np, u_np = np.asarray(z, np.float64), np.asarray(u, np.float64)
    errs, notes = [], []
    if n <= size["numpy_max_n"]:
        numpy_s, _, want = repeat(
            lambda: _numpy_chunked(functools.partial(numpy_fn, p_np), _numpy_chunk(params), z_np, u_np),
            size["runs"],
            size["budget_s"],
        )
        row.update(numpy_s=numpy_s, vs_numpy=numpy_s / wall_s)
        errs.append(_rel_err(got, want))
    else:
        notes.append(f"numpy reference only up to N={size['numpy_max_n']:.0e} (time)")
    if pyit2fls_n:
        from benchmarks import pyit2fls_reference as pyref

        tsk, k = pyref.tsk_system(p_np), min(pyit2fls_n, n)
        inputs = pyref.tsk_inputs(p_np, z_np[:k], u_np[:k])
        tic = time.perf_counter()
        want = pyref.tsk_predict(tsk, inputs)
        per_sample = (time.perf_counter() - tic) / k
        row.update(pyit2fls_s=per_sample * n, vs_pyit2fls=per_sample * n / wall_s)
        errs.append(_rel_err(np.asarray(got)[:k], want))
        notes.append(f"pyit2fls timed on {k} samples, scaled to N")
    return {**row, "max_err": max(errs) if errs else "", "note": "; ".join(notes)}


def inference(size: dict) -> Iterator[dict]:
    target = {"cpu": 3.0, "gpu": 50.0}.get(jax.default_backend())
    for n, rules, degree in size["inference"]:
        row = _model_row(
            "inference",
            "b_weighted",
            n,
            rules,
            degree,
            size,
            type_reduction="b_weighted",
            numpy_fn=ref.predict_b_weighted,
        )
        if target and n == _M and "vs_numpy" in row:
            set_target(row, f">={target:g}x numpy", row["vs_numpy"] >= target)
        yield row


def _km_centre(p, z, u):
    lower, upper = ref.predict_interval_km(p, z, u)
    return 0.5 * (lower + upper)


def km(size: dict) -> Iterator[dict]:
    from benchmarks import pyit2fls_reference as pyref

    n_tr, n_model = size["pyit2fls_n"]
    for n in size["km_n"]:
        for rules in size["km_rules"]:
            yield _km_type_reduction(n, rules, size, n_tr, pyref)
    for n in size["km_model_n"]:
        yield _model_row(
            "km",
            "model",
            n,
            16 if n > 10_000 else 4,
            1,
            size,
            type_reduction="km",
            numpy_fn=_km_centre,
            pyit2fls_n=n_model,
        )


def _km_type_reduction(n: int, rules: int, size: dict, n_ref: int, pyref) -> dict:
    spec = jax.ShapeDtypeStruct((n, rules), jnp.float32)
    compiled, compile_s = compile_aot(karnik_mendel, spec, spec, spec)
    row = new_row(
        "km",
        "type_reduction",
        n=n,
        rules=rules,
        compile_s=compile_s,
        xla_mem_mb=round((program_bytes(compiled) or 0) / 2**20),
    )
    if note := too_big(compiled):
        return {**row, "note": note}
    host = problems.random_intervals(n, rules)
    with PeakMemory() as mem:
        args = jax.device_put(host)
        wall_s, runs, (y_l, y_r) = repeat(lambda: compiled(*args), size["runs"], size["budget_s"])
    k = min(n_ref, n)
    tic = time.perf_counter()
    want = pyref.km_intervals(*(a[:k] for a in host))
    per_sample = (time.perf_counter() - tic) / k
    m = min(n, size["numpy_max_n"])
    numpy_s, _, _ = repeat(
        lambda: ref.karnik_mendel_iterative(*(a[:m].astype(np.float64) for a in host)), size["runs"], size["budget_s"]
    )
    got = np.stack([np.asarray(y_l)[:k], np.asarray(y_r)[:k]], 1)
    row.update(
        wall_s=wall_s,
        runs=runs,
        peak_mem_mb=mem.mb,
        throughput=n / wall_s,
        unit="samples/s",
        numpy_s=numpy_s * n / m,
        vs_numpy=numpy_s * n / m / wall_s,
        pyit2fls_s=per_sample * n,
        vs_pyit2fls=per_sample * n / wall_s,
        max_err=_rel_err(got, want),
        note=f"pyit2fls timed on {k} samples" + (f", numpy on {m}" if m < n else "") + ", scaled to N",
    )
    set_target(row, ">=1000x pyit2fls", row["vs_pyit2fls"] >= 1000)
    return row


def _training_data(trials: int):
    """Standardised LS inputs of a ``LS_RULES``-rule degree-1 model on ``trials × 199`` samples."""
    z, u, y = problems.spring_damper(trials * problems.SAMPLES_PER_TRIAL, seed=1)
    params = problems.random_params(z, u, LS_RULES, 1)
    return params, z, u, y


def lstsq_init(size: dict) -> Iterator[dict]:
    cfg = LstsqConfig(ridge=1e-7, degree_penalty=0.0, huber_delta=1.345)  # the robust IRLS of the experiments
    for trials in size["trials"]:
        for mode in ("local", "global"):
            yield _lstsq_row(trials, mode, cfg, size)


def _lstsq_row(trials: int, mode: str, cfg: LstsqConfig, size: dict) -> dict:
    params, z, u, y = _training_data(trials)
    n = z.shape[0]

    def init(params, z, u, y, w):
        z_std, u_std = (z - params.scaler.z_mean) / params.scaler.z_scale, u / params.scaler.u_scale
        feats = jax.vmap(consequent_features, in_axes=(0, 0, None))(z_std, u_std, params.degree)
        firing = jax.vmap(normalized_firing_one, in_axes=(None, 0))(params, z)
        return lstsq.fit_rule_coefficients(
            feats, y, firing, w, mode=mode, ridge=cfg.ridge, huber_delta=cfg.huber_delta, iters=cfg.irls_iters
        )

    w = jnp.ones((n,), z.dtype)
    compiled, compile_s = compile_aot(init, *specs((params, z, u, y, w)))
    row = new_row(
        "lstsq",
        mode,
        n=n,
        rules=LS_RULES,
        degree=1,
        trials=trials,
        compile_s=compile_s,
        xla_mem_mb=round((program_bytes(compiled) or 0) / 2**20),
    )
    if note := too_big(compiled):
        return {**row, "note": note}
    with PeakMemory() as mem:
        wall_s, runs, _ = repeat(lambda: compiled(params, z, u, y, w), size["runs"], size["budget_s"])
    return {
        **row,
        "wall_s": wall_s,
        "runs": runs,
        "peak_mem_mb": mem.mb,
        "throughput": n / wall_s,
        "unit": "samples/s",
        "note": f"{cfg.irls_iters} Huber-IRLS iterations, ridge {cfg.ridge:g}",
    }


def epoch(size: dict) -> Iterator[dict]:
    cfg = FinetuneConfig(method="gradient")  # one Adam step on every parameter
    for trials in size["trials"]:
        yield _epoch_row(trials, cfg, size)


def _epoch_row(trials: int, cfg: FinetuneConfig, size: dict) -> dict:
    params, z, u, y = _training_data(trials)
    n = z.shape[0]
    held = jax.random.uniform(jax.random.key(0), (n,)) < cfg.val_fraction
    batch = Batch(z, u, y, jnp.where(held, 0.0, 1.0), jnp.where(held, 1.0, 0.0))
    state = init_state(params, batch, jax.random.key(1), cfg)
    compiled, compile_s = compile_aot(lambda s, b: run_epochs(s, b, 1, cfg), *specs((state, batch)))
    row = new_row(
        "epoch",
        f"{cfg.optimizer} full-batch",
        n=n,
        rules=LS_RULES,
        degree=1,
        trials=trials,
        compile_s=compile_s,
        xla_mem_mb=round((program_bytes(compiled) or 0) / 2**20),
    )
    if note := too_big(compiled):
        return {**row, "note": note}
    with PeakMemory() as mem:
        wall_s, runs, _ = repeat(lambda: compiled(state, batch), size["runs"], size["budget_s"])
    return {
        **row,
        "wall_s": wall_s,
        "runs": runs,
        "peak_mem_mb": mem.mb,
        "throughput": n / wall_s,
        "unit": "samples/s",
        "note": "one gradient step + validation loss",
    }
