"""Atomic file writing: a temporary file beside the target, then a rename.

A reader never sees a half-written file, and a killed writer leaves the old
file (or none) in place, never a truncated one.
"""
from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes files private; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_json(path: str | os.PathLike, obj, indent: int | None = 1) -> Path:
    """Write `obj` as JSON to `path` atomically."""
    return atomic_write(path, json.dumps(obj, indent=indent).encode())


def atomic_save_npz(path: str | os.PathLike, **arrays: np.ndarray) -> Path:
    """Write arrays as a compressed `.npz` to `path` atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write(path, buf.getvalue())


def atomic_save_png(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write a uint8 (H, W) or (H, W, 3) image as PNG to `path` atomically."""
    import cv2

    img = image if image.ndim == 2 else image[..., ::-1]  # OpenCV wants BGR
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
    if not ok:
        raise ValueError(f"could not encode an image of shape {image.shape} as PNG")
    return atomic_write(path, buf.tobytes())
