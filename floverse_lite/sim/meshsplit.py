"""Split large meshes into pieces pybullet accepts (its shapes hold at most 131,072 vertices).

pybullet copies a mesh given as arrays into fixed-size shared-memory buffers:
`createCollisionShape` and `createVisualShape` fail (`pybullet.error:
createCollisionShape failed`) for more than `MAX_VERTICES` = 131,072 vertices
or `MAX_INDICES` = 524,288 triangle indices (B3_MAX_NUM_VERTICES and
B3_MAX_NUM_INDICES of its shared-memory API; both limits measured with
pybullet 3.2.7, see `tests/test_meshsplit.py`). Real exports are often one mesh
of that size or far larger (a scanned house has millions of faces), so the
simulator hands pybullet such a part in pieces.

A part is cut recursively along the longest side (world x, y or z) of its
face centroids' bounding box, at the median centroid, until every piece fits.
Pieces are therefore compact in space (good for pybullet's broad phase and for
the simulator's frustum culling) and every face lands in exactly one piece, so
the pieces together are the same surface: the same collisions, the same frames.
Units are those of the input (metres, world frame, in the kit).
"""
from __future__ import annotations

import numpy as np

MAX_VERTICES = 131_072      # vertices per pybullet mesh shape (B3_MAX_NUM_VERTICES)
MAX_INDICES = 524_288       # triangle indices per pybullet mesh shape (B3_MAX_NUM_INDICES), 3 per face


def split_mesh(vertices: np.ndarray, faces: np.ndarray, max_vertices: int = MAX_VERTICES,
               max_faces: int = MAX_INDICES // 3) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cut an indexed mesh into pieces of at most `max_vertices` used vertices and `max_faces` faces.

    vertices: (V, 3) float, faces: (F, 3) int indices into them. Returns a list of
    (vertices (v, 3), faces (f, 3) int64 into those vertices) whose faces are exactly
    the input faces, each once; a mesh that already fits comes back as one piece
    (unused vertices dropped only when it is cut).
    """
    vertices, faces = np.asarray(vertices), np.asarray(faces, np.int64)
    if max_vertices < 3 or max_faces < 1:
        raise ValueError(f"max_vertices must be >= 3 and max_faces >= 1, not {max_vertices}, {max_faces}")
    if len(faces) <= max_faces and len(vertices) <= max_vertices:
        return [(vertices, faces)]

    def fits(idx: np.ndarray) -> bool:
        return len(idx) <= max_faces and len(np.unique(faces[idx])) <= max_vertices

    out = []
    for idx in _bisect(vertices[faces].mean(1), fits):
        used, local = np.unique(faces[idx], return_inverse=True)
        out.append((vertices[used], local.reshape(-1, 3).astype(np.int64)))
    return out


def split_triangles(triangles: np.ndarray, max_triangles: int = MAX_VERTICES // 3) -> list[np.ndarray]:
    """Cut a triangle soup (F, 3, 3) (three vertices of its own per triangle, as the simulator's
    flat-shaded visual shapes are) into pieces of at most `max_triangles` triangles; returns
    (f, 3, 3) arrays whose triangles are exactly the input ones, each once."""
    triangles = np.asarray(triangles)
    if max_triangles < 1:
        raise ValueError(f"max_triangles must be >= 1, not {max_triangles}")
    if len(triangles) <= max_triangles:
        return [triangles]
    return [triangles[idx] for idx in _bisect(triangles.mean(1), lambda idx: len(idx) <= max_triangles)]


def _bisect(centroids: np.ndarray, fits) -> list[np.ndarray]:
    """Index arrays of a recursive median cut of the points `centroids` (N, 3) until `fits(idx)`.

    Deterministic (stable sorts); pieces come out in depth-first order, low side first.
    """
    out, stack = [], [np.arange(len(centroids))]
    while stack:
        idx = stack.pop()
        if len(idx) <= 1 or fits(idx):
            out.append(idx)
            continue
        c = centroids[idx]
        axis = int(np.argmax(c.max(0) - c.min(0)))
        order = idx[np.argsort(c[:, axis], kind="stable")]
        half = len(order) // 2
        stack.append(order[half:])      # popped second
        stack.append(order[:half])      # popped first: low side first in the output
    return out
