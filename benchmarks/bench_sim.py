"""Speed of the MJX pressing simulator: compile and run time for 150, 1024 and 8192 trials.

    python benchmarks/bench_sim.py                       # 150, 1024, 8192 trials
    python benchmarks/bench_sim.py --trials 150 --chunk-size 1024
    python benchmarks/bench_sim.py --quick               # 12 trials, smoke test
    python benchmarks/bench_sim.py --host-devices 2      # CPU: split the batch over 2 host devices

Each trial is ``duration / dt`` physics steps (2 s at 1 ms = 2000 steps for the paper config).
"compile s" is model build + calibration + XLA compilation of one chunk (``jit(vmap(rollout)).lower().compile()``);
"run s" is the wall time of all chunks through the compiled function (steps/s = trials ×
steps / run s).  Prints ``jax.devices()`` and one table row per size; no assertions.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=str(ROOT / "configs" / "pressing.yaml"))
    p.add_argument("--trials", type=int, nargs="+", default=[150, 1024, 8192])
    p.add_argument("--chunk-size", type=int, default=None,
                   help="trials per compiled call (default: the config's physics.chunk_size)")
    p.add_argument("--host-devices", type=int, default=None,
                   help="CPU only: number of XLA host devices to split each chunk over")
    p.add_argument("--quick", action="store_true", help="12 trials only")
    args = p.parse_args()
    if args.host_devices:  # must be set before jax is imported
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                                   + f" --xla_force_host_platform_device_count={args.host_devices}")
    import jax
    import numpy as np

    from fuzzyjax.sim import load_pressing_config, pressing

    sizes = [12] if args.quick else args.trials
    base = load_pressing_config(args.config)
    steps = round(base.trials.duration / base.physics.dt)
    print(f"jax {jax.__version__} devices: {jax.devices()}")
    print(f"config {args.config}: {steps} physics steps per trial (dt = {base.physics.dt:g} s)")
    print(f"{'trials':>7} {'chunk':>6} {'steps':>6} {'compile s':>10} {'run s':>8} {'total s':>8} {'steps/s':>10}")
    for n in sizes:
        per_level = -(-n // 3)
        chunk = min(args.chunk_size or base.physics.chunk_size, 3 * per_level)
        config = load_pressing_config({**base.to_dict(), "trials": {**base.to_dict()["trials"], "per_level": per_level},
                                       "physics": {**base.to_dict()["physics"], "chunk_size": chunk}})
        tic = time.perf_counter()
        sim = pressing.make_simulator(config)
        traj, material = pressing.sample_trials(config, jax.random.key(0))
        traj, material = jax.tree.map(lambda a: a[:n], (traj, material))
        example = jax.tree.map(lambda a: a[np.minimum(np.arange(chunk), n - 1)], (traj, material))
        sharding = pressing._trial_sharding(chunk)
        if sharding is not None:
            example = jax.device_put(example, sharding)
        compiled = sim.batched.lower(*example).compile()
        compile_s = time.perf_counter() - tic
        # run_batched calls sim.batched, whose cache now holds this executable.
        tic = time.perf_counter()
        out = pressing.run_batched(sim, traj, material, chunk_size=chunk, progress=False)
        run_s = time.perf_counter() - tic
        del compiled, out
        print(f"{n:>7} {chunk:>6} {steps:>6} {compile_s:>10.1f} {run_s:>8.1f} {compile_s + run_s:>8.1f} "
              f"{n * steps / run_s:>10.3g}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
