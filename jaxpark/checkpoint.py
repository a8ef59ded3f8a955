"""Checkpoints of whole training states and small policy exports (actor + config).

- :class:`Checkpointer`: ``save(step, state)`` / ``restore(like, step=None)`` /
  :meth:`~Checkpointer.restore_latest` of any pytree (the whole
  :class:`~jaxpark.agents.trainer.TrainingState`: the agent's networks and optimisers, the lots,
  the replay buffer, counters, PRNG key, demonstrations), keeping the last ``keep`` checkpoints.
- :func:`export_policy` / :func:`read_policy`: a policy directory with ``policy.json`` (format,
  method, the training config including the env config) and ``params.msgpack`` (only the
  actor's parameters), a few hundred kB: what ``evaluate`` and ``plan`` need.

A checkpoint is a folder ``STEP/`` holding ``state.msgpack`` (the state, flax msgpack: one file,
written by this process alone) and ``jaxpark_manifest.json`` (the size and SHA-256 of every file
of the folder, what the caller records with it, and a checksum of the manifest itself). It
cannot be half there: ``save`` writes both into a hidden ``.STEP.tmp-PID`` folder, flushes them
to disk, and only then renames the folder to ``STEP``; a save that was killed leaves a hidden
folder, which the next :class:`Checkpointer` removes. ``restore`` checks every file against the
manifest before reading it (a truncated, zeroed, changed or missing file is named) and the
restored arrays against the expected structure; :meth:`~Checkpointer.restore_latest` takes the
newest checkpoint that passes, moving each damaged one aside to ``STEP.corrupt`` and saying why.
Old steps are deleted only after a newer checkpoint was written whole, so the last good
checkpoint is never deleted. A save that fails (a full disk) raises :class:`CheckpointError`
(one line) and leaves the checkpoints as they were. Folders written by orbax (``STEP/default/``,
before 2026-12-16) still restore, through orbax.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
from typing import Any, Callable

import jax
import numpy as np
from flax import serialization

from jaxpark.fileio import WriteError, atomic_write, write_bytes

POLICY_FORMAT = "jaxpark-policy/1"
POLICY_FILE = "policy.json"
PARAMS_FILE = "params.msgpack"
STATE_FILE = "state.msgpack"
MANIFEST_FILE = "jaxpark_manifest.json"
MANIFEST_FORMAT = "jaxpark-checkpoint/1"
ORBAX_ITEM = "default"     #: the orbax item folder of a checkpoint written by orbax's CheckpointManager
CORRUPT_SUFFIX = ".corrupt"


class CheckpointError(OSError):
    """A checkpoint could not be saved or restored; ``str(e)`` is one line saying which and why.

    ``kind``: ``"damaged"`` (a file differs from its manifest, or the manifest is unreadable),
    ``"unreadable"`` (orbax cannot read an old checkpoint that has no manifest), ``"mismatch"``
    (whole, but not the expected structure: another config), ``"save"`` or ``"missing"``."""

    def __init__(self, message: str, kind: str = "damaged"):
        super().__init__(message)
        self.kind = kind

    def __str__(self) -> str:
        return str(self.args[0])


def _reason(error: BaseException, limit: int = 200) -> str:
    """The first line of an exception's message."""
    if isinstance(error, OSError) and error.strerror:
        text = error.strerror + (f": {error.filename}" if error.filename else "")
    else:
        text = str(error).strip() or type(error).__name__
    text = text.splitlines()[0] if text else type(error).__name__
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _file_digest(path: str) -> tuple[int, str]:
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return size, h.hexdigest()


def _fsync_dir(path: str) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _is_zeros(path: str) -> bool:
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            if block.count(0) != len(block):
                return False
    return True


def _write_file(path: str, data: bytes) -> None:
    """Writes ``data`` to a new file ``path`` and flushes it to disk (tests replace this to
    simulate a full disk)."""
    with open(path, "xb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _manifest_checksum(manifest: dict) -> str:
    body = {k: v for k, v in manifest.items() if k != "checksum"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _manifest_bytes(manifest: dict) -> bytes:
    """The bytes a manifest is saved as (and must still be, byte for byte, when it is read)."""
    return (json.dumps(manifest, separators=(",", ":")) + "\n").encode()


def _orbax_restore(path: str, abstract: Any) -> Any:
    """An old checkpoint's orbax item (zero-size arrays were stored as one-element placeholders)."""
    import orbax.checkpoint as ocp

    abstract = jax.tree_util.tree_map(
        lambda x: jax.ShapeDtypeStruct(x.shape if np.prod(x.shape) else (1,), x.dtype), abstract)
    with ocp.Checkpointer(ocp.StandardCheckpointHandler()) as ckptr:
        return ckptr.restore(path, args=ocp.args.StandardRestore(abstract))


def list_steps(directory: str | os.PathLike) -> list[int]:
    """The steps of the checkpoint folders in ``directory``, oldest first ([] when there is none)."""
    directory = os.fspath(directory)
    try:
        names = os.listdir(directory)
    except OSError:
        return []
    return sorted(int(n) for n in names if n.isdigit() and os.path.isdir(os.path.join(directory, n)))


class Checkpointer:
    """Checkpoints of a pytree under ``directory``: one folder per step, the last ``keep`` kept
    (``read_only``: only to look, nothing created or removed: no save, and ``restore_latest``
    moves nothing aside; the other processes of a multi-process run read the checkpoints so).

    ``save(step, state, record=None)`` writes a whole checkpoint or raises :class:`CheckpointError`;
    ``restore(like, step=None)`` verifies and restores one; ``restore_latest(like)`` falls back
    to the newest one that restores. ``record`` (a JSON-able dict) is stored in the checkpoint's
    manifest and comes back from :meth:`record` / :meth:`restore_latest`.
    """

    def __init__(self, directory: str | os.PathLike, keep: int = 2, read_only: bool = False):
        self.directory = os.path.abspath(os.fspath(directory))
        self.keep = max(1, int(keep))
        self.read_only = bool(read_only)
        if read_only:    # to look at a run's checkpoints (verify, restore) without touching anything
            return
        try:
            os.makedirs(self.directory, exist_ok=True)
        except OSError as e:
            raise CheckpointError(f"cannot create the checkpoint directory {self.directory}: {_reason(e)}",
                                  "save") from None
        self.remove_partial()

    # -- listing ------------------------------------------------------------------------------

    def path(self, step: int) -> str:
        return os.path.join(self.directory, str(int(step)))

    def all_steps(self) -> list[int]:
        """The steps of the finished checkpoints, oldest first (not yet verified)."""
        return list_steps(self.directory)

    def latest_step(self) -> int | None:
        steps = self.all_steps()
        return steps[-1] if steps else None

    def remove_partial(self) -> list[str]:
        """Removes what killed saves left (``.STEP.tmp-*`` folders); returns their names."""
        try:
            names = [n for n in os.listdir(self.directory) if n.startswith(".") and ".tmp" in n]
        except OSError:
            return []
        for n in names:
            shutil.rmtree(os.path.join(self.directory, n), ignore_errors=True)
        return names

    # -- saving -------------------------------------------------------------------------------

    def save(self, step: int, state: Any, record: dict | None = None) -> None:
        """Writes the checkpoint of ``step`` whole (or not at all: :class:`CheckpointError`), then
        deletes the steps older than the newest ``keep``."""
        step = int(step)
        final = self.path(step)
        tmp = os.path.join(self.directory, f".{step}.tmp-{os.getpid()}")
        try:
            blob = serialization.to_bytes(jax.device_get(state))
            try:
                free = shutil.disk_usage(self.directory).free
            except OSError:
                free = None
            if free is not None and free < len(blob) + (1 << 20):
                raise OSError(f"not enough space ({len(blob) / 1e6:.1f} MB needed, {free / 1e6:.1f} MB free)")
            shutil.rmtree(tmp, ignore_errors=True)
            os.makedirs(tmp)
            _write_file(os.path.join(tmp, STATE_FILE), blob)
            files = {STATE_FILE: [len(blob), hashlib.sha256(blob).hexdigest()]}
            del blob
            manifest = {"format": MANIFEST_FORMAT, "step": step, "record": record or {}, "files": files}
            manifest["checksum"] = _manifest_checksum(manifest)
            _write_file(os.path.join(tmp, MANIFEST_FILE), _manifest_bytes(manifest))
            if os.path.lexists(final):
                shutil.rmtree(final)
            os.rename(tmp, final)
            _fsync_dir(self.directory)
        except Exception as e:  # noqa: BLE001 - a full disk, a read-only one, a state that does not serialise
            shutil.rmtree(tmp, ignore_errors=True)
            raise CheckpointError(f"cannot save checkpoint {step} in {self.directory}: {_reason(e)}", "save") from None
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        self._prune(step)

    def _prune(self, newest: int) -> None:
        older = [s for s in self.all_steps() if s < newest]
        for s in older[:max(0, len(older) - (self.keep - 1))]:
            shutil.rmtree(self.path(s), ignore_errors=True)

    # -- restoring ----------------------------------------------------------------------------

    def manifest(self, step: int) -> dict | None:
        """The manifest of ``step`` (None for an old orbax checkpoint without one);
        :class:`CheckpointError` when it is damaged."""
        path = os.path.join(self.path(step), MANIFEST_FILE)
        if not os.path.exists(path):
            return None
        try:
            with open(path, "rb") as f:
                raw = f.read()
            manifest = json.loads(raw.decode("utf-8"))
        except (OSError, ValueError) as e:
            raise CheckpointError(f"{MANIFEST_FILE} is unreadable ({_reason(e, 80)})") from None
        if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT \
                or not isinstance(manifest.get("files"), dict):
            raise CheckpointError(f"{MANIFEST_FILE} is unreadable (not a jaxpark checkpoint manifest)")
        if manifest.get("checksum") != _manifest_checksum(manifest):
            raise CheckpointError(f"{MANIFEST_FILE} is corrupt (its checksum does not match its content)")
        if raw != _manifest_bytes(manifest):   # e.g. a 17th digit changed: the same float, other bytes
            raise CheckpointError(f"{MANIFEST_FILE} is corrupt (its bytes differ from what was saved)")
        return manifest

    def record(self, step: int) -> dict:
        """What ``save(..., record=...)`` stored with ``step`` ({} when nothing)."""
        try:
            manifest = self.manifest(step)
        except CheckpointError:
            return {}
        return dict(manifest.get("record") or {}) if manifest else {}

    def verify(self, step: int) -> None:
        """Checks every file of ``step`` against its manifest; :class:`CheckpointError` naming
        the first file that is missing, truncated, zeroed or changed."""
        root = self.path(step)
        if not os.path.isdir(root):
            raise CheckpointError("no such checkpoint", "missing")
        manifest = self.manifest(step)
        if manifest is None:
            if not os.path.isdir(os.path.join(root, ORBAX_ITEM)):
                raise CheckpointError(f"it has no {MANIFEST_FILE} (not a checkpoint, or a save cut short)")
            return   # an old orbax checkpoint: orbax's restore is its only check
        for rel, entry in sorted(manifest["files"].items()):
            path = os.path.join(root, rel)
            size, digest = int(entry[0]), str(entry[1])
            if not os.path.isfile(path):
                raise CheckpointError(f"{rel} is missing")
            try:
                actual, actual_digest = _file_digest(path)
            except OSError as e:
                raise CheckpointError(f"{rel} is unreadable ({_reason(e, 80)})") from None
            if actual < size:
                raise CheckpointError(f"{rel} is truncated ({actual} of {size} bytes)")
            if actual > size:
                raise CheckpointError(f"{rel} has {actual} bytes, {size} were saved")
            if actual_digest != digest:
                what = "zeroed" if _is_zeros(path) else "corrupt (its content differs from what was saved)"
                raise CheckpointError(f"{rel} is {what}")

    def restore(self, like: Any, step: int | None = None) -> Any:
        """Verifies and restores the checkpoint at ``step`` (default: the latest) into the
        structure of ``like`` (a pytree of arrays or of ``jax.ShapeDtypeStruct``);
        :class:`CheckpointError` (one line) when it is damaged or does not fit ``like``."""
        step = self.latest_step() if step is None else int(step)
        if step is None:
            raise CheckpointError(f"no checkpoint in {self.directory}", "missing")
        self.verify(step)
        abstract = jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(np.shape(x), x.dtype), like)
        root = self.path(step)
        if self.manifest(step) is None:            # an old orbax checkpoint
            try:
                restored = _orbax_restore(os.path.join(root, ORBAX_ITEM), abstract)
            except Exception as e:  # noqa: BLE001 - orbax and tensorstore raise many types
                raise CheckpointError(f"orbax cannot read it ({_reason(e, 120)})", "unreadable") from None
            restored = jax.tree_util.tree_map(lambda r, a: r if np.prod(a.shape) else np.zeros(a.shape, a.dtype),
                                              restored, abstract)
        else:
            try:
                with open(os.path.join(root, STATE_FILE), "rb") as f:
                    restored = serialization.from_bytes(abstract, f.read())
            except Exception as e:  # noqa: BLE001 - flax raises many types on a structure mismatch
                raise CheckpointError(f"checkpoint {step} is whole but does not fit this run's training state "
                                      f"(another config? {_reason(e, 120)})", "mismatch") from None
        try:
            ok = jax.tree_util.tree_structure(restored) == jax.tree_util.tree_structure(abstract) and all(
                np.shape(r) == a.shape and np.dtype(r.dtype) == np.dtype(a.dtype)
                for r, a in zip(jax.tree_util.tree_leaves(restored), jax.tree_util.tree_leaves(abstract)))
        except Exception:  # noqa: BLE001
            ok = False
        if not ok:
            raise CheckpointError(f"checkpoint {step} is whole but does not fit this run's training state "
                                  f"(arrays of other shapes: another config?)", "mismatch")
        return jax.tree_util.tree_map(jax.numpy.asarray, restored)

    def restore_latest(self, like: Any, on_skip: Callable[[int, str, str | None], None] | None = None):
        """``(state, step, record)`` of the newest checkpoint that restores (``(None, None, {})``
        when none does). Each newer one that is damaged is renamed ``STEP.corrupt`` (kept for a
        look, never taken again; an old orbax one that orbax cannot read stays in place) and
        reported as ``on_skip(step, reason, moved_to)``. A whole checkpoint that does not fit
        ``like`` (another config) raises its :class:`CheckpointError` (``kind`` ``"mismatch"``):
        it is not skipped, and nothing is moved."""
        for step in reversed(self.all_steps()):
            try:
                state = self.restore(like, step)
            except CheckpointError as e:
                if e.kind == "mismatch":
                    raise
                moved = None
                if e.kind == "damaged" and not self.read_only:
                    aside = self.path(step) + CORRUPT_SUFFIX
                    try:
                        shutil.rmtree(aside, ignore_errors=True)
                        os.rename(self.path(step), aside)
                        moved = aside
                    except OSError:
                        pass
                if on_skip is not None:
                    on_skip(step, str(e), moved)
                continue
            return state, step, self.record(step)
        return None, None, {}

    def close(self) -> None:
        """Nothing to release (kept for callers of the orbax-manager version)."""


def _replace_dir(tmp: str, final: str) -> None:
    """Puts the folder ``tmp`` in the place of ``final`` (renames; the old one is deleted after)."""
    old = os.path.join(os.path.dirname(final), f".{os.path.basename(final)}.old")
    shutil.rmtree(old, ignore_errors=True)
    if os.path.lexists(final):
        os.rename(final, old)
    os.rename(tmp, final)
    shutil.rmtree(old, ignore_errors=True)
    _fsync_dir(os.path.dirname(final) or ".")


def recover_dir(final: str) -> None:
    """Puts back ``final`` if a kill fell between the two renames of :func:`_replace_dir`."""
    old = os.path.join(os.path.dirname(final), f".{os.path.basename(final)}.old")
    if not os.path.lexists(final) and os.path.isdir(old):
        with contextlib.suppress(OSError):
            os.rename(old, final)


def export_policy(directory: str | os.PathLike, method: str, config: dict, params: Any, extra: dict | None = None) -> str:
    """Writes a policy directory: ``policy.json`` (method, training config) and ``params.msgpack``.

    Both files go into a hidden folder beside ``directory`` that is then renamed into its place,
    so the directory holds the old policy or the new one, never a mix; a failure raises
    :class:`~jaxpark.fileio.WriteError` (one line) and leaves the old policy."""
    directory = os.path.abspath(os.fspath(directory))
    parent = os.path.dirname(directory)
    meta = {"format": POLICY_FORMAT, "method": method, "config": config, **(extra or {})}
    blob = serialization.to_bytes(jax.device_get(params))
    text = json.dumps(meta, indent=1) + "\n"
    tmp = os.path.join(parent, f".{os.path.basename(directory)}.tmp-{os.getpid()}")
    try:
        recover_dir(directory)
        os.makedirs(parent, exist_ok=True)
        shutil.rmtree(tmp, ignore_errors=True)
        os.makedirs(tmp)
        write_bytes(os.path.join(tmp, PARAMS_FILE), blob)
        with atomic_write(os.path.join(tmp, POLICY_FILE)) as f:
            f.write(text)
        _replace_dir(tmp, directory)
    except BaseException as e:
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(e, OSError) and not isinstance(e, WriteError):
            raise WriteError(f"cannot write {directory}: {_reason(e)}") from None
        if isinstance(e, WriteError):
            raise WriteError(f"cannot write {directory}: {str(e).rsplit(': ', 1)[-1]}") from None
        raise
    return directory


def read_policy(directory: str | os.PathLike) -> tuple[dict, bytes]:
    """``(meta, params_bytes)`` of a policy directory; ``ValueError`` (one line naming the path and
    what is wrong) when it is not one."""
    directory = os.fspath(directory)
    meta_path = os.path.join(directory, POLICY_FILE)
    params_path = os.path.join(directory, PARAMS_FILE)
    what = (f"a policy directory holds {POLICY_FILE} and {PARAMS_FILE}, as python -m jaxpark.train writes them "
            f"into OUT/policy")
    if os.path.isfile(directory):
        if os.path.basename(directory) in (POLICY_FILE, PARAMS_FILE):
            raise ValueError(f"{directory} is a file: give the policy directory that holds it "
                             f"({os.path.dirname(directory) or '.'})")
        raise ValueError(f"{directory} is a file, not a policy directory ({what})")
    if not os.path.exists(directory):
        raise ValueError(f"{directory}: no such policy directory")
    if not os.path.isdir(directory):
        raise ValueError(f"{directory} is not a directory ({what})")
    missing = [n for n in (POLICY_FILE, PARAMS_FILE) if not os.path.isfile(os.path.join(directory, n))]
    if missing:
        raise ValueError(f"{directory} is not a jaxpark policy: it has no {' and no '.join(missing)} ({what})")
    try:
        with open(meta_path, encoding="utf-8") as f:
            meta = json.load(f)
    except UnicodeDecodeError:
        raise ValueError(f"{meta_path}: not UTF-8 text, so not a {POLICY_FORMAT} file") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{meta_path}: not valid JSON ({e.msg} at line {e.lineno} column {e.colno})") from None
    except RecursionError:
        raise ValueError(f"{meta_path}: not valid JSON (nested too deeply)") from None
    except OSError as e:
        raise ValueError(f"{meta_path}: cannot read it ({_reason(e)})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{meta_path}: holds a JSON {type(meta).__name__}, not a policy description "
                         f"(an object with format, method and config)")
    if "format" not in meta:
        raise ValueError(f"{meta_path}: no 'format' key, so not a {POLICY_FORMAT} file")
    if meta["format"] != POLICY_FORMAT:
        raise ValueError(f"{meta_path}: format is {meta['format']!r}, not {POLICY_FORMAT!r}")
    try:
        with open(params_path, "rb") as f:
            blob = f.read()
    except OSError as e:
        raise ValueError(f"{params_path}: cannot read it ({_reason(e)})") from None
    if not blob:
        raise ValueError(f"{params_path} is empty (the export was cut short; export the policy again)")
    return meta, blob
