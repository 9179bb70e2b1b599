"""End-to-end workloads: the few-shot sweep, the MJX trial simulation and ``fuzzyjax.fit``.

All compile inside library calls (``fuzzyjax.sweep.evaluate``, ``pressing.run_batched``,
``fuzzyjax.fit``). For sweep and sim, ``compile_s`` is the first pass minus the median of the
later passes (compilation plus one-time set-up such as building and calibrating the MuJoCo
model), and ``wall_s`` is that median; for fit, ``compile_s`` is JAX's own compile time inside
the first call (:class:`benchmarks.measure.CompileTime`).

sweep  ``configs/fewshot.yaml``: every model × fraction × seed through
       :func:`fuzzyjax.sweep.evaluate` with the config's fixed settings (its ``select:`` block,
       which repeats such a pass per candidate and fold, is not run; no files written);
       ``full`` is the config as it stands (7 fractions × 10 seeds × 4 models on the 150-trial
       data set), ``small`` one seed, ``tiny`` two models on 6 synthetic trials.
sim    ``configs/pressing.yaml`` with the trial count changed (2 s trials at 1 ms: 2000 physics
       steps each); throughput in physics steps (trials × steps) per second.
fit    ``fuzzyjax.fit(z, y, key=0)`` on ``sin(x0) cos(x1)`` with 2 % noise
       (:func:`benchmarks.problems.sincos`, N training samples), in one run on the same data:
       ``default`` is ``FitConfig()`` (hybrid training: global LS consequents every step, premise
       by Adam), ``gradient`` the gradient method (:data:`GRADIENT_CONFIG`: Adam on every
       parameter after a local Huber LS). Each is called twice: ``compile_s`` from the first
       call, ``wall_s`` the second (same shapes, nothing to compile), ``epochs`` the epochs run,
       ``test_nrmse`` the RMSE on 5000 fresh samples against the noise-free target over its
       standard deviation, ``ratio`` default / gradient ``wall_s`` (target at N = 2·10^4 on the
       CPU: at most 2). ``select K=5`` is one call of ``fit`` with a ``SelectConfig`` of one
       structure (degree 1, radius 0.3) and 16 strengths (:data:`SELECT_RIDGES` ×
       :data:`SELECT_DEGREE_PENALTIES`): 16 × 5 fold fits in one vmap, then the refit. It runs
       once (it is long); its ``wall_s`` is that call minus its compile time, ``ratio`` that over
       the default fit's ``wall_s`` (target: at most 5); the note has the first-call ratio and
       ``info.selection.seconds`` alone. ``tiny`` caps every fit at 20 epochs (a smoke test).
compile the program of one sweep point's fit (:func:`fuzzyjax.fit.fit_point`) per model, with the
       fixed settings of ``configs/fewshot.yaml`` on N random samples of the pressing data's shapes
       (9 premises, 3 axes), traced, lowered and compiled ahead of time: ``compile_s`` and ``wall_s``
       are those seconds (:func:`benchmarks.measure.compile_aot`), ``xla_mem_mb`` its buffers, the note
       the lines of its optimised HLO.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import jax
import numpy as np

from benchmarks import problems
from benchmarks.measure import CompileTime, PeakMemory, compile_aot, program_bytes, specs
from benchmarks.table import new_row, set_target
from fuzzyjax.config import FinetuneConfig, FitConfig, LstsqConfig, SelectConfig

ROOT = Path(__file__).resolve().parents[1]

# the fit workload: the defaults before hybrid training, and the selection's candidates
GRADIENT_CONFIG = FitConfig(
    lstsq=LstsqConfig(mode="local", ridge=1e-3, degree_penalty=0.0, huber_delta=1.345),
    finetune=FinetuneConfig(method="gradient", patience=50),
)
SELECT_FOLDS = 5
SELECT_RIDGES = (1e-7, 1e-5, 1e-3, 1e-1)
SELECT_DEGREE_PENALTIES = (0.0, 1e-4, 1e-2, 1.0)
FIT_TEST_N = 5000


def _passes(fn: Callable[[], object], n: int) -> tuple[float, float, int]:
    """``(compile_s, wall_s, runs)`` from ``n >= 2`` passes of ``fn``: the first compiles.

    ``compile_s`` is not clipped: a negative value says the later passes ran slower than the
    first (other load on the machine), which a clipped 0 would hide."""
    times = []
    for _ in range(n):
        tic = time.perf_counter()
        jax.block_until_ready(jax.tree.leaves(fn()))
        times.append(time.perf_counter() - tic)
    wall = float(np.median(times[1:]))
    return times[0] - wall, wall, n - 1


def _sweep_setup(scale: str):
    from fuzzyjax.force.config import FewshotConfig
    from fuzzyjax.force.data import load_or_simulate
    from fuzzyjax.schema import from_dict, load_yaml

    raw = load_yaml(ROOT / "configs" / "fewshot.yaml")
    if scale == "small":
        raw["sweep"]["seeds"] = 1
    if scale == "tiny":
        raw["sweep"].update(fractions=[0.5], seeds=1, models=["lkv_paper", "it2pfmbl"])
        raw["fit"]["clustering"]["n_rules"] = 3
        raw["fit"]["finetune"].update(method="gradient", epochs=2, batch_size=64, steps_per_epoch=2)
    cfg = from_dict(FewshotConfig, raw)
    if scale == "tiny":
        trials = problems.spring_damper_trials(6)
    else:
        trials = load_or_simulate(ROOT / cfg.data.path, ROOT / cfg.data.simulate, cfg.data.seed)
    return cfg, trials


def sweep(size: dict) -> Iterator[dict]:
    from fuzzyjax.force.data import dynamics_dataset, sweep_points
    from fuzzyjax.force.models import model_spec
    from fuzzyjax.sweep import evaluate

    scale = size["sweep"]
    cfg, trials = _sweep_setup(scale)
    z, u, y = dynamics_dataset(trials)
    train, val, grid = sweep_points(trials.depth_level, cfg.sweep.fractions, cfg.sweep.seeds, cfg.sweep.val_trials)
    keys = jax.random.split(jax.random.key(cfg.data.seed), len(grid))
    passes = {"tiny": 2, "small": 3, "full": 4}[scale]
    common = {"n": len(grid), "trials": trials.n_trials, "unit": "fits/s"}
    total_c = total_w = 0.0
    for name in cfg.sweep.models:
        spec = model_spec(name, cfg.fit)
        run = functools.partial(
            evaluate,
            spec.config,
            z,
            spec.signal_of(u),
            y,
            y,
            train,
            keys,
            trials.depth_level,
            val_masks=val if cfg.sweep.val_trials > 0 else None,
            batch_size=cfg.sweep.batch_size,
            devices=cfg.sweep.devices,
        )
        with PeakMemory() as mem:
            compile_s, wall_s, runs = _passes(run, passes)
        total_c, total_w = total_c + compile_s, total_w + wall_s
        yield new_row(
            "sweep",
            name,
            rules=spec.config.clustering.n_rules,
            compile_s=compile_s,
            wall_s=wall_s,
            runs=runs,
            throughput=len(grid) / wall_s,
            peak_mem_mb=mem.mb,
            note=f"{len(cfg.sweep.fractions)} fractions x {cfg.sweep.seeds} seeds",
            **common,
        )
    row = new_row(
        "sweep",
        "all models",
        compile_s=total_c,
        wall_s=total_w,
        runs=passes - 1,
        throughput=len(grid) * len(cfg.sweep.models) / total_w,
        note=f"first pass (compile included) {total_c + total_w:.3g} s",
        **common,
    )
    if scale == "full" and jax.default_backend() == "gpu":
        set_target(row, "<60 s first pass", total_c + total_w < 60)
    yield row


SIM_FIXED_CHUNK = 1024  # the chunk the auto size is measured against


def sim(size: dict) -> Iterator[dict]:
    from fuzzyjax.schema import load_config
    from fuzzyjax.sim import PressingConfig

    base = load_config(PressingConfig, ROOT / "configs" / "pressing.yaml").to_dict()
    for n in size["sim_trials"]:
        per_level = -(-n // 3)
        config = load_config(PressingConfig, {**base, "trials": {**base["trials"], "per_level": per_level}})
        # the config's chunk size (auto: from the free memory) beside a fixed 1024 where that splits the trials
        for chunk in ["auto", *([SIM_FIXED_CHUNK] if n > SIM_FIXED_CHUNK else [])]:
            yield _sim_row(config, n, chunk)


def _sim_row(config, n: int, chunk) -> dict:
    from fuzzyjax.sim import pressing

    steps = round(config.trials.duration / config.physics.dt)
    traj, material = jax.tree.map(lambda a: a[:n], pressing.sample_trials(config, jax.random.key(0)))
    sim_ = pressing.make_simulator(config)
    auto = chunk == "auto"
    if auto:
        chunk = pressing.auto_chunk_size(sim_, n)
    label = f"chunk auto = {chunk}" if auto else f"chunk {chunk}"

    def run():
        return pressing.run_batched(sim_, traj, material, chunk_size=chunk)

    # each pass moves every chunk's results to the host, as simulate() does; a big CPU run
    # (minutes per pass) gets one timed pass after the compiling one
    passes = 2 if n * steps > 10**7 and jax.default_backend() == "cpu" else 3
    with PeakMemory() as mem:
        compile_s, wall_s, runs = _passes(run, passes)
    row = new_row(
        "sim",
        label,
        n=n * steps,
        trials=n,
        compile_s=compile_s,
        wall_s=wall_s,
        runs=runs,
        throughput=n * steps / wall_s,
        unit="steps/s",
        peak_mem_mb=mem.mb,
        note=f"{steps} steps per trial; n = total physics steps",
    )
    if jax.default_backend() == "gpu":
        set_target(row, ">=1e6 steps/s", row["throughput"] >= 1e6)
        if n >= 8192 and auto:
            set_target(row, ">=5e6 steps/s at 8192+ trials", row["throughput"] >= 5e6)
    return row


def _timed_fit(z, y, config: FitConfig):
    """One ``fuzzyjax.fit``: ``(seconds, compile, start, params, info)``, ``compile`` the
    :class:`CompileTime` of the call and ``start`` its ``time.perf_counter()``."""
    import fuzzyjax

    with CompileTime() as compile_time:
        start = time.perf_counter()
        params, info = fuzzyjax.fit(z, y, config=config, key=0, return_info=True)
        jax.block_until_ready((params, info.train_state))
        seconds = time.perf_counter() - start
    return seconds, compile_time, start, params, info


def _test_nrmse(params, z_test, y_test) -> float:
    import fuzzyjax

    pred = np.asarray(fuzzyjax.predict(params, z_test), np.float64)[:, 0]
    return float(np.sqrt(np.mean(np.square(pred - y_test))) / np.std(y_test))


def fit(size: dict) -> Iterator[dict]:
    import dataclasses

    n, epochs = size["fit"]["n"], size["fit"]["epochs"]
    z, y, _ = problems.sincos(n, seed=0)
    z_test, _, y_test = problems.sincos(FIT_TEST_N, seed=1)
    select = SelectConfig(
        folds=SELECT_FOLDS, degrees=(1,), radii=(0.3,), ridges=SELECT_RIDGES, degree_penalties=SELECT_DEGREE_PENALTIES
    )
    configs = {
        "default": FitConfig(),
        "fixed penalty": FitConfig(lstsq=LstsqConfig(ridge=1e-7, degree_penalty=0.0)),
        "gradient": GRADIENT_CONFIG,
        "select": FitConfig(select=select),
    }
    cap = ""
    if epochs is not None:
        configs = {
            k: dataclasses.replace(c, finetune=dataclasses.replace(c.finetune, epochs=epochs))
            for k, c in configs.items()
        }
        cap = f"; epochs capped at {epochs}"
    rows, first = {}, {}
    for name, what in (
        ("default", "hybrid: global LS each step, premise by Adam; LS penalty by 5-fold CV of 16 strengths"),
        ("fixed penalty", "the default with ridge 1e-7 and no degree penalty: no LS cross-validation"),
        ("gradient", "Adam on every parameter after a local Huber LS, patience 50"),
    ):
        with PeakMemory() as mem:
            first[name], compile_time, _, _, _ = _timed_fit(z, y, configs[name])
            wall_s, _, _, params, info = _timed_fit(z, y, configs[name])
        rows[name] = new_row(
            "fit",
            name,
            n=n,
            rules=params.n_rules,
            degree=params.degree,
            compile_s=compile_time.seconds,
            wall_s=wall_s,
            runs=1,
            throughput=1 / wall_s,
            unit="fits/s",
            peak_mem_mb=mem.mb,
            epochs=int(info.train_state.step),
            test_nrmse=_test_nrmse(params, z_test, y_test),
            note=f"first call {first[name]:.3g} s; {what}{cap}",
        )
    default, fixed, gradient = rows["default"], rows["fixed penalty"], rows["gradient"]
    default["ratio"] = default["wall_s"] / gradient["wall_s"]
    default["note"] += f"; first calls {first['default'] / first['gradient']:.3g}x gradient"
    fixed["ratio"] = default["wall_s"] / fixed["wall_s"]
    fixed["note"] += f"; ratio: the default over this (first calls {first['default'] / first['fixed penalty']:.3g}x)"
    if n == 20_000 and jax.default_backend() == "cpu":
        set_target(default, "<=2x gradient", default["ratio"] <= 2)
    yield default
    yield fixed
    yield gradient

    with PeakMemory() as mem:
        seconds, compile_time, start, params, info = _timed_fit(z, y, configs["select"])
    sel = info.selection
    fits = SELECT_FOLDS * len(SELECT_RIDGES) * len(SELECT_DEGREE_PENALTIES)
    wall_s = seconds - compile_time.seconds
    select_s = sel.seconds - compile_time.until(start + sel.seconds)
    row = new_row(
        "fit",
        f"select K={SELECT_FOLDS}",
        n=n,
        rules=params.n_rules,
        degree=params.degree,
        compile_s=compile_time.seconds,
        wall_s=wall_s,
        runs=1,
        throughput=(fits + 1) / wall_s,
        unit="fits/s",
        peak_mem_mb=mem.mb,
        epochs=int(info.train_state.step),
        test_nrmse=_test_nrmse(params, z_test, y_test),
        ratio=wall_s / default["wall_s"],
        note=f"one call {seconds:.3g} s with compile ({seconds / first['default']:.3g}x the default's "
        f"first call); selection alone {select_s:.3g} s = {select_s / default['wall_s']:.3g}x the "
        f"default fit; {fits} fold fits in one vmap + refit; chose ridge {sel.chosen['ridge']:g}, "
        f"degree penalty {sel.chosen['degree_penalty']:g}{cap}",
    )
    set_target(row, "<=5x one fit", row["ratio"] <= 5)
    yield row


def fewshot_fit_points(n: int, models):
    """``(name, spec, args)`` per model of ``configs/fewshot.yaml`` (its fixed settings): one sweep
    point's :func:`fuzzyjax.fit.fit_point` arguments ``(z, y, u, weights, val_weights, key)`` on
    ``n`` random samples, seeded, the same for every caller."""
    from fuzzyjax.force.config import FewshotConfig
    from fuzzyjax.force.models import model_spec
    from fuzzyjax.schema import load_config

    cfg = load_config(FewshotConfig, ROOT / "configs" / "fewshot.yaml")
    rng = np.random.default_rng(0)
    z, y = rng.normal(size=(n, 9)).astype(np.float32), rng.normal(size=(n, 3)).astype(np.float32)
    w = np.ones(n, np.float32)
    for name in models:
        spec = model_spec(name, cfg.fit)
        u = rng.normal(size=(n, len(spec.columns(3)))).astype(np.float32)
        yield name, spec, (z, y, u, w, np.zeros_like(w), jax.random.key(0))


def compile_fit(size: dict) -> Iterator[dict]:
    from fuzzyjax.fit import fit_point

    n, models = size["compile"]
    for name, spec, point in fewshot_fit_points(n, models):
        args = specs(point)
        compiled, seconds = compile_aot(functools.partial(fit_point, config=spec.config), *args)
        lines = compiled.as_text().count("\n")
        yield new_row(
            "compile",
            name,
            n=n,
            rules=spec.config.clustering.n_rules,
            degree=spec.config.model.degree,
            compile_s=seconds,
            wall_s=seconds,
            throughput=1 / seconds,
            unit="programs/s",
            xla_mem_mb=round((program_bytes(compiled) or 0) / 2**20),
            note=f"fit_point of configs/fewshot.yaml's fixed settings; {lines} lines of optimised HLO",
        )
