"""Pixel <-> world conventions shared by floor plans and navigable maps.

A top-down raster of `shape` (rows, cols) covers the world box whose
north-west corner is `origin` = (x, y) in metres: the *outer* corner of pixel
row 0, column 0. Columns run along +x, rows along -y (north up), and one pixel
is `resolution` metres wide. Pixel (r, c) covers world
x in [ox + c*res, ox + (c+1)*res) and y in (oy - (r+1)*res, oy - r*res].

Continuous pixel coordinates (row, col) put the centre of pixel (r, c) at
(r + 0.5, c + 0.5), so `pixel_to_world` and `world_to_pixel` are exact
inverses of each other, and `world_to_index` floors them to integer indices.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FloorPlanError
from ..fileio import atomic_save_png, atomic_write_json


@dataclass(frozen=True)
class GridFrame:
    """Where a raster sits in the world: metres per pixel, corner, and shape (rows, cols)."""

    resolution: float            # metres per pixel
    origin: tuple[float, float]  # world (x, y) of the outer corner of pixel (0, 0), metres
    shape: tuple[int, int]       # (rows, cols)

    @staticmethod
    def around(xy_min, xy_max, resolution: float, pad: float = 0.0) -> "GridFrame":
        """The frame covering the world box [xy_min, xy_max] (metres) plus `pad` on every side."""
        x0, y0 = float(xy_min[0]) - pad, float(xy_min[1]) - pad
        x1, y1 = float(xy_max[0]) + pad, float(xy_max[1]) + pad
        cols = int(np.ceil((x1 - x0) / resolution))
        rows = int(np.ceil((y1 - y0) / resolution))
        return GridFrame(float(resolution), (x0, y1), (rows, cols))

    def world_to_pixel(self, xy) -> np.ndarray:
        """(..., 2) world (x, y), metres -> (..., 2) continuous pixel (row, col)."""
        xy = np.asarray(xy, float)
        col = (xy[..., 0] - self.origin[0]) / self.resolution
        row = (self.origin[1] - xy[..., 1]) / self.resolution
        return np.stack([row, col], axis=-1)

    def pixel_to_world(self, rc) -> np.ndarray:
        """(..., 2) continuous pixel (row, col) -> (..., 2) world (x, y), metres."""
        rc = np.asarray(rc, float)
        x = self.origin[0] + rc[..., 1] * self.resolution
        y = self.origin[1] - rc[..., 0] * self.resolution
        return np.stack([x, y], axis=-1)

    def world_to_index(self, xy) -> np.ndarray:
        """(..., 2) world (x, y) -> (..., 2) int64 (row, col) of the pixel containing it."""
        return np.floor(self.world_to_pixel(xy)).astype(np.int64)

    def index_to_world(self, rc) -> np.ndarray:
        """(..., 2) integer (row, col) -> (..., 2) world (x, y) of that pixel's centre."""
        return self.pixel_to_world(np.asarray(rc, float) + 0.5)

    def contains(self, rc) -> np.ndarray:
        """(...,) bool: integer (row, col) inside the raster."""
        rc = np.asarray(rc)
        return (rc[..., 0] >= 0) & (rc[..., 0] < self.shape[0]) & (rc[..., 1] >= 0) & (rc[..., 1] < self.shape[1])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max), world metres, of the raster's outer edges, for matplotlib's
        `imshow(image, extent=frame.extent)` (origin "upper", the default)."""
        x0, y1 = self.origin
        return (x0, x0 + self.shape[1] * self.resolution, y1 - self.shape[0] * self.resolution, y1)

    def to_json(self) -> dict:
        """{"resolution": m per pixel, "origin": [x, y] world m, "shape": [rows, cols]}."""
        return {"resolution": self.resolution, "origin": [self.origin[0], self.origin[1]],
                "shape": [int(self.shape[0]), int(self.shape[1])]}


def save_raster(png: str | os.PathLike, image: np.ndarray, frame: GridFrame, **extra) -> None:
    """Save a uint8 raster as PNG plus a JSON beside it (same stem) with its frame and `extra` fields."""
    png = Path(png)
    if image.shape[:2] != tuple(frame.shape):
        raise ValueError(f"image shape {image.shape[:2]} does not match the frame's {frame.shape}")
    atomic_save_png(png, image)
    atomic_write_json(png.with_suffix(".json"), {**frame.to_json(), **extra})


def load_raster(png: str | os.PathLike) -> tuple[np.ndarray, GridFrame, dict]:
    """Load a raster saved by `save_raster`: (image uint8 (H, W), frame, the JSON's other fields)."""
    import cv2

    png = Path(png)
    meta_path = png.with_suffix(".json")
    if not png.is_file() or not meta_path.is_file():
        raise FloorPlanError(f"raster {png} needs both {png.name} and {meta_path.name}; one is missing")
    img = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FloorPlanError(f"{png} is not a readable PNG image")
    try:
        meta = json.loads(meta_path.read_text())
        frame = GridFrame(float(meta.pop("resolution")), tuple(float(v) for v in meta.pop("origin")),
                          tuple(int(v) for v in meta.pop("shape", img.shape[:2])))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise FloorPlanError(f"{meta_path} lacks a valid resolution/origin ({e})") from e
    if img.shape[:2] != frame.shape:
        raise FloorPlanError(f"{png} is {img.shape[:2]} pixels but {meta_path.name} says {frame.shape}")
    if img.ndim == 3:
        img = img[..., ::-1].copy()
    return img, frame, meta


def any_pool(mask: np.ndarray, k: int, pad: bool = False) -> np.ndarray:
    """(ceil(H / k), ceil(W / k)) bool: a coarse cell is True when any of the k x k pixels of `mask` (H, W) under it
    is; pixels beyond the mask's edge (the last row and column of cells may overhang it) read `pad`.

    E.g. the cells of a floor plan holding any wall pixel (`mask = plan.image == 0`)."""
    H, W = mask.shape
    h, w = -(-H // k), -(-W // k)
    full = np.full((h * k, w * k), bool(pad))
    full[:H, :W] = mask
    return full.reshape(h, k, w, k).any(axis=(1, 3))

