"""Whether a fit is the same from one process to the next.

    python -m benchmarks.repeat_fit [MODEL ...]

compiles and runs one sweep point's fit (:func:`fuzzyjax.fit.fit_point`) of each model of
``configs/fewshot.yaml`` (its fixed settings; default pfmb and it2pfmbl) on 2 000 seeded random
samples, and prints a hash of the fitted parameters' bytes. Run it in two processes and compare
the lines: equal hashes are bit-equal models from two compilations. The persistent compilation
cache is not used (library use), so each process compiles its own programs.
"""

from __future__ import annotations

import functools
import hashlib
import sys

import jax
import numpy as np

from benchmarks.end_to_end import fewshot_fit_points

N_SAMPLES = 2000


def params_hash(params) -> str:
    """The first 16 hex digits of the SHA-256 of every array leaf's bytes, in tree order."""
    data = b"".join(np.asarray(a).tobytes() for a in jax.tree.leaves(params) if hasattr(a, "shape"))
    return hashlib.sha256(data).hexdigest()[:16]


def main(argv: list[str] | None = None) -> int:
    from fuzzyjax.fit import fit_point

    names = (sys.argv[1:] if argv is None else argv) or ["pfmb", "it2pfmbl"]
    # the compile benchmark's inputs (python -m benchmarks --only compile)
    for name, spec, point in fewshot_fit_points(N_SAMPLES, names):
        params, _ = jax.jit(functools.partial(fit_point, config=spec.config))(*point)
        print(f"{name}: {jax.default_backend()} params sha256 {params_hash(params)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
