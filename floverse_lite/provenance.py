"""What made a run: content hashes, agent fingerprints and the manifest of a run folder.

Every output folder of the kit (an evaluation, a training run, a DAgger round, a dataset) holds a
manifest, a JSON file that says what made it:

- the settings that change its records (an `EvalConfig`, a `TrainConfig`, ...);
- a fingerprint of what acted (`checkpoint_fingerprint`: a checkpoint's sha256 and size;
  `kit_fingerprint`: the kit's version and a hash of the modules that define a classical agent or
  the expert; `code_fingerprint`: a user's agent factory or class by qualified name and a hash of
  its source file);
- what only says how it ran (batch size, workers, the kit's version, file paths), kept out of the
  comparison.

A rerun into the same folder compares its manifest with the stored one field by field
(`check_manifest`). Settings that may only grow (more episodes per scene) extend the run; any other
difference refuses with one `RunMismatch` naming each field (old -> new) and the two ways to start
fresh: another folder, or `overwrite` (the `--overwrite` flag), which clears the folder's earlier
results first (`clear_folder`). A folder that holds no records yet is fresh whatever its manifest
says, so a run that failed before its first record never blocks the corrected command. A manifest
written by an older version of the kit lacks some fields: those are not compared.

The names of trained runs come from `run_name`: a checkpoint's stem, or for a generic stem
(checkpoint, ckpt, model, last, best, final, ema) the name of the folder that holds it, so
`runs/abl_no_plan/checkpoint.pt` is named `abl_no_plan`.
"""
from __future__ import annotations

import hashlib
import inspect
import json
import shutil
import sys
from pathlib import Path

from .errors import FloverseError
from .fileio import atomic_write_json

HASH_CHUNK = 1 << 20                     # bytes read at a time when hashing a file
GENERIC_STEMS = ("checkpoint", "ckpt", "model", "last", "best", "final", "ema")
SHOWN_HASH = 12                          # hex digits of a hash shown in an error message


class RunMismatch(FloverseError):
    """A rerun into a folder whose records were made by other settings or another agent."""


# ----------------------------------------------------------------------------- hashes and fingerprints


def file_sha256(path) -> str:
    """The sha256 of a file's bytes (hex), read in chunks of HASH_CHUNK bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(HASH_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def files_sha256(paths) -> str:
    """One sha256 (hex) over several files: each file's name and content hash, in the order given."""
    h = hashlib.sha256()
    for p in paths:
        h.update(f"{Path(p).name}:{file_sha256(p)}\n".encode())
    return h.hexdigest()


def kit_version() -> str:
    """The kit's version (`floverse_lite.__version__`)."""
    from . import __version__

    return __version__


def checkpoint_fingerprint(path) -> dict:
    """{"kind": "checkpoint", "sha256", "bytes", "path"} of a checkpoint file; the path is for the reader
    (a moved file is the same agent). Raises FloverseError when the file does not exist."""
    p = Path(path)
    if not p.is_file():
        raise FloverseError(f"checkpoint {p} does not exist: give the path of a file written by `train`")
    return {"kind": "checkpoint", "sha256": file_sha256(p), "bytes": p.stat().st_size, "path": str(p.resolve())}


def kit_fingerprint(name: str, modules) -> dict:
    """{"kind": "kit", "name", "kit", "sha256"}: an agent the kit defines (a classical baseline, the
    expert), by its name, the kit's version and one hash over the source files of `modules`."""
    files = [inspect.getsourcefile(m) for m in modules]
    return {"kind": "kit", "name": name, "kit": kit_version(), "sha256": files_sha256(files)}


def code_fingerprint(obj) -> dict:
    """{"kind": "code", "name", "sha256", "file"}: a user's agent factory or class by its qualified name
    and the hash of the source file that defines it (an instance stands for its class, a
    `functools.partial` for its function). An object whose source cannot be found (defined at an
    interactive prompt) gets the hash of its qualified name alone, and "file": None."""
    target = getattr(obj, "func", obj)                         # functools.partial
    if not (inspect.isclass(target) or inspect.isfunction(target) or inspect.ismethod(target)):
        target = type(target)
    name = f"{getattr(target, '__module__', '?')}.{getattr(target, '__qualname__', type(target).__name__)}"
    try:
        file = inspect.getsourcefile(target)
    except TypeError:
        file = None
    if file is None or not Path(file).is_file():
        return {"kind": "code", "name": name, "sha256": hashlib.sha256(name.encode()).hexdigest(), "file": None}
    return {"kind": "code", "name": name, "sha256": file_sha256(file), "file": str(Path(file).resolve())}


def run_name(checkpoint) -> str:
    """The name of a trained run: the checkpoint's stem, or its folder's name when the stem is generic
    (GENERIC_STEMS): `runs/abl_no_plan/checkpoint.pt` -> "abl_no_plan", `data_samples/threediff.pt` ->
    "threediff"."""
    p = Path(checkpoint)
    if p.stem.lower() in GENERIC_STEMS and p.resolve().parent.name:
        return p.resolve().parent.name
    return p.stem


# ----------------------------------------------------------------------------- the manifest


def read_manifest(path) -> dict:
    """A manifest's dict ({} when the file does not exist). Raises RunMismatch for a file that is not JSON."""
    p = Path(path)
    if not p.is_file():
        return {}
    try:
        got = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RunMismatch(f"{p} is not valid JSON ({e}); delete it, or give another output folder") from e
    if not isinstance(got, dict):
        raise RunMismatch(f"{p} does not hold a manifest (a JSON object); delete it, or give another output folder")
    return got


def differences(old: dict, new: dict, ignore=(), grows=()) -> list[str]:
    """Fields (dotted paths, e.g. "config.protocol.n_samples") that differ, as "field: old -> new".

    ignore: paths (or their prefixes) never compared; grows: paths whose value may grow (a new value at
    least the old one extends the run). A field the old manifest lacks is not compared (an older
    format did not record it).
    """
    out = []
    for path, a, b in _pairs(old, new):
        if any(path == p or path.startswith(p + ".") for p in ignore):
            continue
        if path in grows and _number(a) and _number(b):
            if b < a:
                out.append(f"{path}: {_show(a)} -> {_show(b)} (it may grow, not shrink)")
            continue
        if a != b:
            out.append(f"{path}: {_show(a)} -> {_show(b)}")
    return out


def check_manifest(path, new: dict, has_records: bool, ignore=(), grows=(), what: str = "results",
                   error=RunMismatch, defaults=None) -> None:
    """Refuse (raise `error`) a rerun whose manifest `new` differs from the one stored at `path`.

    Nothing is compared when the folder holds no records yet (`has_records` False) or has no manifest.
    defaults: {dotted path: value} of fields added after older manifests were written, with the value
    every such older run had; a stored manifest lacking one is compared as if it held that value.
    The message names every differing field and how to start fresh (see the module docstring).
    """
    if not has_records:
        return
    old = read_manifest(path)
    if not old:
        return
    for dotted, value in (defaults or {}).items():
        *parents, leaf = dotted.split(".")
        node = old
        for k in parents:
            node = node.get(k) if isinstance(node, dict) else None
        if isinstance(node, dict) and leaf not in node:
            node[leaf] = value
    diff = differences(old, json.loads(json.dumps(new)), ignore, grows)
    if diff:
        raise error(f"{Path(path).parent} holds {what} made with other settings: {'; '.join(diff)}. Its records "
                    "and this run's would mix, so nothing was run: give another output folder for a new run, "
                    "or rerun with overwrite=True (--overwrite on the command line) to clear this folder's "
                    "earlier results first")


def write_manifest(path, manifest: dict) -> Path:
    """Write a manifest atomically (JSON, one field a line)."""
    return atomic_write_json(path, json.loads(json.dumps(manifest)))


def clear_folder(folder, patterns, say: bool = True) -> list[Path]:
    """Delete what `patterns` (globs relative to `folder`) match, files and folders; returns what was deleted.

    With `say`, one line on stderr names the folder and how many entries went, so that an overwrite is
    never silent.
    """
    root = Path(folder)
    gone = sorted({p for pat in patterns for p in root.glob(pat)})
    for p in gone:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()
    if say and gone:
        names = ", ".join(str(p.relative_to(root)) for p in gone[:5]) + (", ..." if len(gone) > 5 else "")
        print(f"overwrite: cleared {len(gone)} earlier result(s) from {root} ({names})", file=sys.stderr)
    return gone


def _pairs(old, new, prefix: str = ""):
    """(path, old value, new value) for every leaf of `new` that `old` also has (dicts are walked)."""
    if not isinstance(new, dict):
        yield prefix, old, new
        return
    for k, b in new.items():
        if not isinstance(old, dict) or k not in old:
            continue
        path = f"{prefix}.{k}" if prefix else str(k)
        a = old[k]
        if isinstance(a, dict) and isinstance(b, dict):
            yield from _pairs(a, b, path)
        else:
            yield path, a, b


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _show(v) -> str:
    if isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v):
        return repr(v[:SHOWN_HASH] + "...")
    return repr(v)
