"""Memory models of the batched computations: the device bytes one fit point, one predicted
sample and one simulated trial take, the free memory of a device, and the batch and chunk sizes
chosen from them.

An estimate for choosing a batch size, not an allocator: a fit point peaks in its robust least
squares (:func:`fit_point_bytes`), a predicted sample in its firing and consequent temporaries
(:func:`predict_sample_bytes`); ``docs/performance.md`` ("Memory model") derives both and compares
them with XLA's compiled bytes, which ``tests/test_memory.py`` keeps within :data:`STATED_FACTOR`.
"""

from __future__ import annotations

import os

import jax

from fuzzyjax.lstsq import GRAM_CHUNK
from fuzzyjax.polynomial import n_monomials

FIT_SYSTEM_SQUARES = 2  # (k, k) arrays per LS system (S and the inverse the sweep builds in place)
FIT_REGRESSOR_COPIES = {"local": 1, "global": 2}  # extra (N, k) regressor matrices beside the systems
FIT_SAMPLE_ARRAYS = 2  # copies of the per-sample terms (features, firing, memberships) live at once
CV_SYSTEM_SQUARES = 3  # (k, k) arrays per cross-validated LS system (S, the inverse and the sweep's carry)
SIM_DATA_COPIES = 4  # simulation state (mjx.Data) copies per trial: the scan carries and the step's temporaries
STATED_FACTOR = 2.0  # tests: compiled temp bytes / model bytes within [1 / factor, factor]
CPU_FRACTION = 0.5  # of the host's available RAM a sweep may plan with (shared with everything else)
GPU_FRACTION = 0.8  # of a GPU's free pool (bytes_limit - bytes_in_use): room for fragmentation


def regressors(n_premise: int, n_signal: int, degree: int) -> int:
    """``K = P q``, the consequent regressors of one rule."""
    return n_monomials(n_premise, degree) * n_signal


def fit_point_bytes(
    n_samples: int,
    n_rules: int,
    n_premise: int,
    n_signal: int,
    n_outputs: int,
    degree: int,
    itemsize: int = 4,
    ls_mode: str = "local",
    robust: bool = True,
    cv_folds: int = 0,
    n_strengths: int = 1,
) -> int:
    """Device bytes of one fit point (:func:`fuzzyjax.fit_rules` as a sweep runs it).

    ``s (S_w n_c k + 2 S_w k^2 + c N k + 2 N (K + R + 2 R d))``: per LS system a chunk of
    ``n_c = min(N, GRAM_CHUNK)`` weighted regressor rows and two ``(k, k)`` arrays (the matrix and its inverse),
    ``c`` = :data:`FIT_REGRESSOR_COPIES` more ``(N, k)`` regressor matrices and :data:`FIT_SAMPLE_ARRAYS` copies
    of the per-sample features, firing and memberships; ``S = R m`` systems of ``k = K`` (local) or ``m`` of
    ``k = R K`` (global), the chunks and matrices shared by the outputs (``S_w = S / m``) when not ``robust``
    (else ``S_w = S``); ``s`` is ``itemsize``, ``K = P q``.
    With ``cv_folds`` (the LS's cross-validation of ``n_strengths`` penalties, all folds x strengths in one vmap)
    add ``s F (S' n_c k + T (3 S' k^2 + 2 N m))``, ``F`` folds, ``T`` strengths, ``S'`` the systems with their
    own matrix (``S / m`` when not ``robust``: the outputs share one matrix and its inverse).
    """
    n, r, m = n_samples, n_rules, n_outputs
    k_rule = regressors(n_premise, n_signal, degree)
    systems, k = (r * m, k_rule) if ls_mode == "local" else (m, r * k_rule)
    weighted = systems if robust else systems // m  # IRLS weights differ per output
    ls = weighted * (min(n, GRAM_CHUNK) * k + FIT_SYSTEM_SQUARES * k * k) + FIT_REGRESSOR_COPIES[ls_mode] * n * k
    per_sample = FIT_SAMPLE_ARRAYS * n * (k_rule + r + 2 * r * n_premise)
    cv = cv_folds * (
        weighted * min(n, GRAM_CHUNK) * k + n_strengths * (CV_SYSTEM_SQUARES * weighted * k * k + 2 * n * m)
    )
    return itemsize * (ls + per_sample + cv)


def predict_sample_bytes(n_rules, n_premise, n_signal, n_outputs, degree, itemsize=4, membership="gauss_std") -> int:
    """Device bytes of one predicted sample of one point (:func:`fuzzyjax.model.predict_one` under ``vmap``).

    ``s (2d + 1 + 2R + C + R m + m)``: the quadratic premise features ``[z², z, 1]``, both log firings
    (``gauss_mean``: its ``R d`` membership terms instead of ``2d + 1 + 2R``), the consequent's temporary ``C``
    (``K`` when ``P <= 2 R m``, else ``P + R m q``: :func:`fuzzyjax.model.rule_outputs`), the rule outputs and
    the output.
    """
    p, rm = n_monomials(n_premise, degree), n_rules * n_outputs
    consequent = p * n_signal if p <= 2 * rm else p + rm * n_signal
    firing = n_rules * n_premise if membership == "gauss_mean" else 2 * n_premise + 1 + 2 * n_rules
    return itemsize * (firing + consequent + rm + n_outputs)


# jax.Device is the compiled xla_client's class, which pyright cannot resolve
def free_bytes(device: jax.Device, sharing: int = 1) -> int:  # pyright: ignore[reportInvalidTypeForm]
    """Bytes a sweep may plan with on ``device``.

    A GPU (or any device with ``memory_stats``): :data:`GPU_FRACTION` of ``bytes_limit -
    bytes_in_use`` (XLA's pool, 75 % of the card by default). A CPU device reports no stats:
    :data:`CPU_FRACTION` of the host's available RAM (``psutil`` if installed, else
    ``os.sysconf``), split over the ``sharing`` devices that live on the same host (forced host
    devices all draw on one RAM).
    """
    stats = device.memory_stats()
    if stats and "bytes_limit" in stats:
        return int(GPU_FRACTION * (stats["bytes_limit"] - stats.get("bytes_in_use", 0)))
    try:
        import psutil

        available = psutil.virtual_memory().available
    except ImportError:
        available = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    return int(CPU_FRACTION * available) // max(sharing, 1)


def batch_size(point_bytes: int, n_points: int, free: int) -> int:
    """Points to vmap at once: as many as fit in ``free`` bytes (at least 1, at most
    ``n_points``), then evened out so that every ``lax.map`` step has the same width (14 points
    that fit 10 at a time run as 2 x 7, not 10 + 4: less memory, one compiled step)."""
    fit = max(1, min(n_points, free // max(point_bytes, 1)))
    steps = -(-n_points // fit)
    return -(-n_points // steps)


def chunk_size(sample_bytes: int, n_samples: int, n_parallel: int, free: int) -> int:
    """Samples per prediction chunk so that ``n_parallel`` points x chunk samples fit in ``free``
    bytes (at least 1, at most ``n_samples``: one chunk, no streaming, when all fit)."""
    return max(1, min(n_samples, free // max(sample_bytes * n_parallel, 1)))


def sim_trial_bytes(data_bytes: int, n_samples: int, n_records: int = 4, itemsize: int = 4) -> int:
    """Device bytes of one simulated trial (a rollout under ``vmap``).

    ``c D + s T r 3``: :data:`SIM_DATA_COPIES` copies of the ``D`` bytes of one simulation state
    (``mjx.Data``) and the trial's record, ``T`` samples of ``r`` 3-vectors (position, velocity,
    F/T and contact force) of ``s`` bytes.
    """
    return SIM_DATA_COPIES * data_bytes + itemsize * n_samples * n_records * 3
