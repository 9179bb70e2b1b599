"""Checkpoints of fine-tuning runs and trained models (orbax-checkpoint), in self-describing folders.

A training step is the folder ``<directory>/<step>/`` with ``state/`` (orbax pytree of the
TrainState, PRNG keys as key data), ``config/config.json`` (the resolved run config),
``layout/layout.json`` (tree structure, leaf shapes / dtypes, PRNG key impls) and
``checksums/checksums.json``; a model (:func:`save_model`) is
``<model>/{params/, config/config.json, layout/layout.json, checksums/checksums.json}``. Saving is
synchronous and atomic (orbax writes ``<step>.orbax-checkpoint-tmp`` and renames it once every item,
the checksums included, is on disk; step listing skips unfinished names).

``checksums.json`` holds the SHA-256 of every array leaf (its dtype, shape and bytes, as saved),
whether the leaf was all finite, and the SHA-256 of the config and layout (their canonical JSON).
Every restore verifies them and refuses a leaf that was finite when saved and is not now.
Folders saved without checksums (their layout does not announce any) are read with a
warning, refusing only non-finite model parameters.

Every failure to read is a :class:`CheckpointError` with a one-line message naming the folder
and the problem; damaged data (missing or corrupt files, a checksum or finiteness failure) is the
subclass :class:`CorruptCheckpointError`, which :func:`resume_train_state` steps back over.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import gc
import hashlib
import json
import logging
import re
import shutil
import sys
import time
import warnings
from pathlib import Path
from typing import Any, NoReturn

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from fuzzyjax.membership import MEMBERSHIPS
from fuzzyjax.model import Params, Scaler
from fuzzyjax.polynomial import MAX_DEGREE
from fuzzyjax.train import TrainState
from fuzzyjax.type_reduction import TYPE_REDUCTIONS

STATE_FORMAT = "fuzzyjax.train_state/1"
MODEL_FORMAT = "fuzzyjax.model/1"
CHECKSUMS_FORMAT = "fuzzyjax.checksums/1"

log = logging.getLogger("fuzzyjax")


class CheckpointError(ValueError):
    """A checkpoint folder is missing, incomplete, corrupt, or does not match what was asked for."""


class CorruptCheckpointError(CheckpointError):
    """A checkpoint folder's files are missing, unreadable or damaged (a checksum or finiteness failure)."""


def _fail(where: Path, what: str, error: type[CheckpointError] = CheckpointError) -> NoReturn:
    raise error(f"{where}: {what}")


def _corrupt(where: Path, what: str) -> NoReturn:
    _fail(where, what, CorruptCheckpointError)


def _summary(err: BaseException) -> str:
    # orbax / tensorstore messages span many lines; the first one names the cause
    lines = str(err).strip().splitlines()
    return f"{type(err).__name__}: {lines[0][:200] if lines else ''}"


def _registry() -> ocp.handlers.DefaultCheckpointHandlerRegistry:
    # JSON items under readable file names instead of orbax's default "metadata"
    registry = ocp.handlers.DefaultCheckpointHandlerRegistry()
    for item in ("config", "layout", "checksums"):
        handler = ocp.handlers.JsonCheckpointHandler(f"{item}.json")
        registry.add(item, ocp.args.JsonSave, handler)
        registry.add(item, ocp.args.JsonRestore, handler)
    return registry


def _manager(directory: Path, keep: int | None = None) -> contextlib.closing:
    """A step manager for ``directory``: writing (prunes to ``keep`` steps) or reading (``keep=None``).

    A reader creates and deletes nothing (orbax prunes only inside ``save``); orbax's own
    ``read_only`` mode would do the same but logs a warning on every call.
    """
    writing = keep is not None
    options = ocp.CheckpointManagerOptions(
        enable_async_checkpointing=False,
        create=writing,
        # a writer removes what an interrupted save left behind (one writer per folder)
        cleanup_tmp_directories=writing,
        preservation_policy=ocp.checkpoint_managers.LatestN(keep) if writing else None,
    )
    return contextlib.closing(ocp.CheckpointManager(directory, options=options, handler_registry=_registry()))


def _checkpointer() -> contextlib.closing:
    return contextlib.closing(ocp.Checkpointer(ocp.CompositeCheckpointHandler(handler_registry=_registry())))


def _json_ready(config: Any, where: Path) -> dict:
    """``config`` as it reads back from JSON (tuples become lists), or a clear error."""
    if not isinstance(config, dict):
        _fail(where, f"config must be a dict, got {type(config).__name__}")
    try:
        return json.loads(json.dumps(config))
    except (TypeError, ValueError) as err:
        _fail(where, f"config is not JSON-serialisable ({err})")


def _differences(saved: Any, given: Any, prefix: str = "") -> list[str]:
    """Dotted key paths where two JSON-like configs differ."""
    if isinstance(saved, dict) and isinstance(given, dict):
        out = []
        for k in sorted(set(saved) | set(given)):
            out += _differences(saved.get(k), given.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    return [] if saved == given else [prefix or "<root>"]


# --- PRNG keys: typed keys cannot be serialised, their raw key data (uint32) can -----------------


def _is_key(leaf) -> bool:
    return jnp.issubdtype(leaf.dtype, jax.dtypes.prng_key)


def _without_keys(tree):
    """``tree`` with every typed PRNG key replaced by its key data; and ``{leaf path: impl name}``."""
    impls = {}

    def raw(path, leaf):
        if not _is_key(leaf):
            return leaf
        impls[jax.tree_util.keystr(path)] = str(jax.random.key_impl(leaf))
        return jax.random.key_data(leaf)

    return jax.tree_util.tree_map_with_path(raw, tree), impls


def _with_keys(tree, impls: dict[str, str]):
    """Inverse of :func:`_without_keys`."""

    def wrap(path, leaf):
        impl = impls.get(jax.tree_util.keystr(path))
        return leaf if impl is None else jax.random.wrap_key_data(leaf, impl=impl)

    return jax.tree_util.tree_map_with_path(wrap, tree)


# --- checksums: what the arrays and JSON items were when saved -----------------------------------


def _leaf_digest(leaf) -> str:
    """SHA-256 of one array leaf: dtype (with byte order), shape and C-order bytes."""
    a = np.ascontiguousarray(np.asarray(leaf))
    h = hashlib.sha256(f"{a.dtype.str}{list(a.shape)}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def _json_digest(obj: Any) -> str:
    # canonical form: a checksum of what the JSON says, not of its whitespace
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _all_finite(leaf) -> bool:
    a = np.asarray(leaf)
    return not np.issubdtype(a.dtype, np.inexact) or bool(np.all(np.isfinite(a)))


def _checksums(tree, items: dict[str, Any]) -> dict:
    """The ``checksums.json`` of a key-free pytree and the JSON ``items`` saved beside it."""
    leaves = {
        jax.tree_util.keystr(p): dict(sha256=_leaf_digest(x), finite=_all_finite(x))
        for p, x in jax.tree_util.tree_flatten_with_path(jax.device_get(tree))[0]
    }
    return dict(format=CHECKSUMS_FORMAT, items={k: _json_digest(v) for k, v in items.items()}, leaves=leaves)


def _has_checksums(where: Path) -> bool:
    """Whether ``where`` was saved with checksums (its layout says so); a folder saved before
    checksums existed is read with a warning."""
    try:
        layout = json.loads((where / "layout" / "layout.json").read_text())
    except (OSError, ValueError):
        return True  # unreadable: the read of the layout reports it
    if not isinstance(layout, dict) or "format" not in layout or "checksums" in layout:
        return True  # damaged, or announcing checksums: the verification reports what is wrong
    log.warning("%s: saved without checksums (an earlier fuzzyjax); its integrity is not verified", where)
    return False


def _check_items(where: Path, sums: Any, meta: dict) -> dict:
    """Verify the JSON items of ``meta`` against ``checksums.json``; returns its leaf table."""
    ok = isinstance(sums, dict) and sums.get("format") == CHECKSUMS_FORMAT
    if not (ok and isinstance(sums.get("leaves"), dict) and isinstance(sums.get("items"), dict)):
        _corrupt(where, "checksums.json is damaged")
    for name, value in meta.items():
        if sums["items"].get(name) != _json_digest(value):
            _corrupt(where, f"{name}.json does not match its checksum (corrupt)")
    return sums["leaves"]


def _check_leaves(where: Path, tree, table: dict | None, must_be_finite=lambda path: False) -> None:
    """Verify every restored leaf: finite if ``must_be_finite(path)`` or if it was finite when
    saved, and the bytes ``table`` (``checksums.json``'s leaves) records. Without a table (a
    folder saved without checksums) only the finiteness ``must_be_finite`` asks for is checked."""
    for p, x in jax.tree_util.tree_flatten_with_path(jax.device_get(tree))[0]:
        path = jax.tree_util.keystr(p)
        saved = {} if table is None else table.get(path)
        if not isinstance(saved, dict):
            _corrupt(where, f"checksums.json lacks the leaf {path}")
        if (must_be_finite(path) or saved.get("finite") is True) and not _all_finite(x):
            _corrupt(where, f"leaf {path} holds NaN or inf (corrupt data)")
        if table is not None and saved.get("sha256") != _leaf_digest(x):
            _corrupt(where, f"leaf {path} does not match its checksum (corrupt data)")


# --- layout: what a folder holds, checked before orbax reads any array ---------------------------


def _static_fields(params: Params) -> dict:
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(Params) if f.metadata.get("static")}


def _layout(tree, impls: dict[str, str], fmt: str, static: dict) -> dict:
    """JSON description of a key-free pytree: structure, ``{path: {shape, dtype}}``, key impls."""
    leaves, treedef = jax.tree_util.tree_flatten_with_path(tree)
    specs = {jax.tree_util.keystr(p): dict(shape=list(x.shape), dtype=str(np.dtype(x.dtype))) for p, x in leaves}
    # "checksums" tells a folder whose checksums.json went missing from one saved without them
    return dict(format=fmt, treedef=str(treedef), static=static, keys=impls, leaves=specs, checksums=CHECKSUMS_FORMAT)


def _check_format(where: Path, layout: Any, fmt: str) -> dict:
    found = layout.get("format") if isinstance(layout, dict) else None
    if found != fmt:
        _fail(where, f"layout.json does not describe a {fmt} checkpoint (format {found!r})")
    return layout


def _check_layout(where: Path, saved: dict, want: dict) -> None:
    """Compare a saved layout with the expected one; the first difference is the error."""
    _check_format(where, saved, want["format"])
    for name, value in want["static"].items():
        if saved["static"].get(name) != value:
            _fail(where, f"params.{name} is {saved['static'].get(name)!r} in the checkpoint, {value!r} in `like`")
    have, need = saved["leaves"], want["leaves"]
    missing, extra = [p for p in need if p not in have], [p for p in have if p not in need]
    if missing or extra:
        _fail(where, f"tree structure differs from `like`: missing {missing[:3]}, unexpected {extra[:3]}")
    for path, spec in need.items():
        if have[path] != spec:
            _fail(where, f"leaf {path} is {have[path]} in the checkpoint, {spec} in `like`")
    if saved["keys"] != want["keys"]:
        _fail(where, f"PRNG key implementations differ: {saved['keys']} saved, {want['keys']} in `like`")
    if saved["treedef"] != want["treedef"]:
        _fail(where, "tree structure (container types, e.g. the optimiser) differs from `like`")


_SETTLE_S = 0.05


def _is_orbax_noise(unraisable) -> bool:
    """Whether an unraisable exception is the echo of a failed orbax read: its abandoned read
    coroutines raising as they are finalised, or tensorstore callbacks posting to its closed loop."""
    err, code = unraisable.exc_value, getattr(unraisable.object, "cr_code", None)
    if isinstance(err, RuntimeError) and str(err) == "Event loop is closed":
        return True
    return code is not None and "orbax" in Path(code.co_filename).parts


@contextlib.contextmanager
def _quiet_orbax():
    """Keep orbax's own reports of a read off stderr: the read's outcome is this module's one line.

    Its log records (absl's "Failed to read Metadata file", asyncio's "Task exception was never
    retrieved"), the "never awaited" warnings and the unraisable exceptions of the coroutines a
    failed read abandons, which are finalised here (``gc.collect``) while the filters are in place.
    """
    loggers = [logging.getLogger(name) for name in ("absl", "asyncio")]
    levels = [lg.level for lg in loggers]
    previous_hook = sys.unraisablehook

    def hook(unraisable):
        if not _is_orbax_noise(unraisable):
            previous_hook(unraisable)

    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    sys.unraisablehook = hook
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="coroutine .* was never awaited", category=RuntimeWarning)
            try:
                yield
            except BaseException:
                # only a failed read leaves coroutines behind; tensorstore's callbacks for its
                # abandoned reads reach the closed loop within milliseconds, so wait for them here
                gc.collect()
                time.sleep(_SETTLE_S)
                raise
    finally:
        sys.unraisablehook = previous_hook
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def _read_failure(where: Path, err: BaseException) -> str:
    """What a failed orbax read says in one line: for a tensorstore error, the leaf it was reading
    and the innermost cause in the last file it names; else the error's first line."""
    # newer tensorstore builds put "[source locations='...']" after each file: noise to a user
    text = re.sub(r"\s*\[source locations='.*?'\]", "", str(err), flags=re.DOTALL).split(" [tensorstore_spec")[0]
    leaf = re.search(r'"([^"/]+)/\.z(?:array|attrs|group)"', text)
    files = list(re.finditer(r'local file "([^"]+)"', text))
    if leaf is None or not files:
        return f"incomplete or corrupt checkpoint ({_summary(err)})"
    damaged = Path(files[-1].group(1))
    with contextlib.suppress(ValueError):
        damaged = damaged.relative_to(where)
    # the text after the innermost file is its cause; with none, the status code (NOT_FOUND, DATA_LOSS)
    cause = text[files[-1].end() :].lstrip(": ").split(";")[0].strip() or text.split(":")[0]
    return f"incomplete or corrupt checkpoint: leaf .{leaf.group(1)} cannot be read ({damaged}: {cause[:200]})"


def _read(where: Path, restore, **items) -> Any:
    """Restore the named orbax items; any orbax / tensorstore failure becomes one clear line."""
    try:
        with _quiet_orbax():
            # a missing item is a KeyError, damaged array files a tensorstore ValueError, bad JSON ...
            return restore(args=ocp.args.Composite(**items))
    except Exception as err:
        _corrupt(where, _read_failure(where, err))


def _read_meta(where: Path, restore) -> tuple[dict, dict | None]:
    """The JSON items ``(layout, config)`` of a folder, verified against its checksums, and the
    checksums of its array leaves (``None`` for a folder saved without checksums)."""
    verified = _has_checksums(where)
    items = dict(layout=ocp.args.JsonRestore(), config=ocp.args.JsonRestore())
    if verified:
        items["checksums"] = ocp.args.JsonRestore()
    meta = dict(_read(where, restore, **items))
    if not verified:
        return meta, None
    sums = meta.pop("checksums")
    return meta, _check_items(where, sums, meta)


# --- training state -----------------------------------------------------------------------------


def latest_step(directory) -> int | None:
    """The newest complete step in ``directory`` (``None`` if there is none or no folder)."""
    directory = Path(directory).absolute()  # orbax (tensorstore) refuses relative paths
    if not directory.is_dir():
        return None
    with _quiet_orbax(), _manager(directory) as m:
        return m.latest_step()


def save_train_state(directory, state: TrainState, config: dict, *, keep: int = 3) -> Path:
    """Save ``state`` atomically as ``directory/<state.step>`` with ``config`` beside it.

    Only the newest ``keep`` steps are kept. Steps must move forward: saving a step at or
    before the latest saved one is an error (resume from it, or use a new folder). Returns the
    step folder.
    """
    directory = Path(directory).absolute()  # orbax (tensorstore) refuses relative paths
    if keep < 1:
        raise ValueError(f"keep: must be >= 1, got {keep}")
    if np.ndim(state.step) != 0:
        _fail(
            directory,
            f"state.step must be a scalar, got shape {np.shape(state.step)}; "
            "save the members of a vmapped state one by one",
        )
    step = int(state.step)
    config = _json_ready(config, directory)
    raw, impls = _without_keys(state)
    layout = _layout(raw, impls, STATE_FORMAT, _static_fields(state.params))
    with _manager(directory, keep) as m:
        latest = m.latest_step()
        if latest is not None and step <= latest:
            _fail(
                directory,
                f"step {step} is not after the latest saved step {latest}; resume from it or use a new folder",
            )
        sums = _checksums(raw, dict(config=config, layout=layout))
        try:
            m.save(
                step,
                args=ocp.args.Composite(
                    state=ocp.args.StandardSave(raw),
                    config=ocp.args.JsonSave(config),
                    layout=ocp.args.JsonSave(layout),
                    checksums=ocp.args.JsonSave(sums),
                ),
            )
        except Exception as err:
            _fail(directory / str(step), f"saving failed ({_summary(err)})")
    return directory / str(step)


def _pick_step(directory: Path, steps: list[int], step: int | None) -> int:
    if not steps:
        unfinished = sorted(p.name for p in directory.glob("*.orbax-checkpoint-tmp*"))
        _fail(directory, "no complete checkpoint step" + (f" (interrupted saves: {unfinished})" if unfinished else ""))
    if step is None:
        return max(steps)
    if step not in steps:
        _fail(directory, f"no complete step {step}; saved steps: {sorted(steps)}")
    return step


def _restore_step(m, directory: Path, step: int, raw_like, want: dict, config: dict | None):
    """The key-free state saved at ``step``, verified (see :func:`restore_train_state`)."""
    where = directory / str(step)
    restore = functools.partial(m.restore, step)
    meta, table = _read_meta(where, restore)
    _check_layout(where, meta["layout"], want)
    if config is not None:
        diff = _differences(meta["config"], _json_ready(config, where))
        if diff:
            _fail(where, f"the saved config differs from the given one at {', '.join(diff[:5])}")
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, raw_like)
    raw = _read(where, restore, state=ocp.args.StandardRestore(abstract))["state"]
    # without checksums only the parameters that early stopping keeps can be held to finiteness:
    # the loss history is NaN where not run, and a diverged run's current parameters may be NaN
    _check_leaves(where, raw, table, lambda path: path.startswith(".best_params"))
    return raw


def _template(directory, like: TrainState) -> tuple[Path, Any, dict, dict]:
    directory = Path(directory).absolute()  # orbax (tensorstore) refuses relative paths
    if not directory.is_dir():
        _fail(directory, "checkpoint folder not found")
    raw_like, impls = _without_keys(like)
    return directory, raw_like, impls, _layout(raw_like, impls, STATE_FORMAT, _static_fields(like.params))


def restore_train_state(
    directory, like: TrainState, step: int | None = None, *, config: dict | None = None
) -> TrainState:
    """Restore the state saved at ``step`` (default: the latest complete one) in ``directory``.

    ``like`` (e.g. :func:`fuzzyjax.train.init_state` for the same data and config) gives the
    structure, static fields, shapes and dtypes; a checkpoint that does not match it is an
    error. With ``config``, the saved config must equal it (a resumed run with another config
    would not reproduce the uninterrupted one). Every leaf is checked against the step's
    checksums: damage is a :class:`CorruptCheckpointError` naming the step folder and the leaf.
    """
    directory, raw_like, impls, want = _template(directory, like)
    with _quiet_orbax(), _manager(directory) as m:
        step = _pick_step(directory, m.all_steps(), step)
        raw = _restore_step(m, directory, step, raw_like, want, config)
    return _with_keys(raw, impls)


def _set_aside(where: Path) -> Path:
    """Rename a corrupt step folder to ``<step>.corrupt`` (``.corrupt-2`` ...): no longer a step, kept to inspect."""
    target, n = where.with_name(f"{where.name}.corrupt"), 1
    while target.exists():
        n += 1
        target = where.with_name(f"{where.name}.corrupt-{n}")
    where.rename(target)
    return target


def resume_train_state(directory, like: TrainState, *, config: dict | None = None) -> TrainState:
    """Restore the newest intact step in ``directory``, to continue its run.

    As :func:`restore_train_state` without ``step``, except that a corrupt step (a
    :class:`CorruptCheckpointError`) is logged in one line and the step before it tried; the
    corrupt steps newer than the one restored are renamed ``<step>.corrupt`` (kept to inspect,
    no longer steps), so that the continued run can save those steps again. A mismatch with
    ``like`` or ``config`` is an error at once; no intact step is a :class:`CorruptCheckpointError`.
    """
    directory, raw_like, impls, want = _template(directory, like)
    with _quiet_orbax(), _manager(directory) as m:
        steps = sorted(m.all_steps(), reverse=True)
        _pick_step(directory, steps, None)  # none at all: the same error as a restore
        bad = []
        for step in steps:
            try:
                raw = _restore_step(m, directory, step, raw_like, want, config)
            except CorruptCheckpointError as err:
                log.warning("%s", err)
                bad.append(step)
                continue
            break
        else:
            _corrupt(directory, f"no intact checkpoint step: every saved step ({', '.join(map(str, bad))}) is corrupt")
    if bad:
        kept = [_set_aside(directory / str(s)).name for s in bad]
        log.warning(
            "%s: falling back to step %d, the newest intact one (the corrupt kept as %s)",
            directory,
            step,
            ", ".join(kept),
        )
    return _with_keys(raw, impls)


# --- trained models -----------------------------------------------------------------------------


def _is_model_folder(directory: Path) -> bool:
    try:
        layout = json.loads((directory / "layout" / "layout.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(layout, dict) and layout.get("format") == MODEL_FORMAT


def _replace_folder(fresh: Path, directory: Path) -> None:
    # two renames: the replaced model is only removed once the new one is in place
    old = directory.with_name(directory.name + ".fuzzyjax-old")
    shutil.rmtree(old, ignore_errors=True)
    directory.rename(old)
    fresh.rename(directory)
    shutil.rmtree(old)


def save_model(directory, params: Params, config: dict) -> Path:
    """Save trained ``params`` with ``config`` to the folder ``directory`` (written atomically).

    An existing model folder there is replaced; any other existing folder is refused, and so
    are parameters holding NaN or inf.
    :func:`load_model` reads it back without a template. Returns ``directory``.
    """
    directory = Path(directory).absolute()  # orbax (tensorstore) refuses relative paths
    config = _json_ready(config, directory)
    if directory.exists() and not _is_model_folder(directory):
        _fail(directory, "exists and is not a fuzzyjax model folder; refusing to overwrite it")
    layout = _layout(params, {}, MODEL_FORMAT, _static_fields(params))
    sums = _checksums(params, dict(config=config, layout=layout))
    for path, leaf in sums["leaves"].items():
        if not leaf["finite"]:
            _fail(directory, f"params{path} holds NaN or inf; refusing to save a model that cannot predict")
    fresh = directory.with_name(directory.name + ".fuzzyjax-new")
    shutil.rmtree(fresh, ignore_errors=True)  # left by an interrupted replacement
    target = fresh if directory.exists() else directory
    with _checkpointer() as c:
        try:
            c.save(
                target,
                args=ocp.args.Composite(
                    params=ocp.args.StandardSave(params),
                    config=ocp.args.JsonSave(config),
                    layout=ocp.args.JsonSave(layout),
                    checksums=ocp.args.JsonSave(sums),
                ),
            )
        except Exception as err:
            _fail(directory, f"saving failed ({_summary(err)})")
    if target == fresh:
        _replace_folder(fresh, directory)
    return directory


def _check_static(where: Path, static: Any) -> dict:
    if not isinstance(static, dict):
        _fail(where, "layout.json lacks the static fields of the model")
    allowed = {"membership": MEMBERSHIPS, "type_reduction": TYPE_REDUCTIONS, "degree": range(MAX_DEGREE + 1)}
    for name, values in allowed.items():
        if static.get(name) not in values:
            _fail(where, f"layout.json: params.{name} = {static.get(name)!r} is not one of {tuple(values)}")
    return static


def _abstract_params(where: Path, layout: dict) -> Params:
    """A :class:`Params` of ``ShapeDtypeStruct`` leaves built from a model layout alone."""
    leaves = layout.get("leaves", {})
    device = jax.sharding.SingleDeviceSharding(jax.devices()[0])

    def spec(path: str) -> jax.ShapeDtypeStruct:
        if path not in leaves:
            _fail(where, f"layout.json lacks the leaf {path}")
        try:
            shape, dtype = tuple(int(n) for n in leaves[path]["shape"]), np.dtype(leaves[path]["dtype"])
        except (KeyError, TypeError, ValueError) as err:
            _fail(where, f"layout.json: leaf {path} has no valid shape and dtype ({_summary(err)})")
        return jax.ShapeDtypeStruct(shape, dtype, sharding=device)

    # an abstract pytree: ShapeDtypeStruct leaves stand where the annotations say Array
    scaler = Scaler(**{f.name: spec(f".scaler.{f.name}") for f in dataclasses.fields(Scaler)})  # pyright: ignore[reportArgumentType]
    arrays = {
        f.name: spec(f".{f.name}")
        for f in dataclasses.fields(Params)
        if not f.metadata.get("static") and f.name not in ("scaler", "conformity")
    }
    # only the layout of a calibrated model has the scores
    conformity = spec(".conformity") if ".conformity" in leaves else None
    static = _check_static(where, layout.get("static"))
    return Params(**arrays, scaler=scaler, conformity=conformity, **static)  # pyright: ignore[reportArgumentType]


def load_model(directory) -> tuple[Params, dict]:
    """Load a model saved by :func:`save_model`: ``(params, config)``; no template needed.

    Every array is checked against the folder's checksums; damage is a
    :class:`CorruptCheckpointError` naming the folder and the first damaged leaf."""
    directory = Path(directory).absolute()  # orbax (tensorstore) refuses relative paths
    if not directory.is_dir():
        _fail(directory, "model folder not found")
    with _quiet_orbax(), _checkpointer() as c:
        restore = functools.partial(c.restore, directory)
        meta, table = _read_meta(directory, restore)
        layout = _check_format(directory, meta["layout"], MODEL_FORMAT)
        abstract = _abstract_params(directory, layout)
        if str(jax.tree_util.tree_structure(abstract)) != layout.get("treedef"):
            _fail(directory, "layout.json does not match the Params structure of this fuzzyjax version")
        params = _read(directory, restore, params=ocp.args.StandardRestore(abstract))["params"]
    # a model's every array must be finite to predict (without checksums, that is all there is to check)
    _check_leaves(directory, params, table, lambda path: True)
    return params, meta["config"]
