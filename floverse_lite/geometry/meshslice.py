"""A mesh as face arrays, cut by a horizontal plane, the cut joined into contours (Alg. A1 steps 2-3).

`MeshFaces.of(x)` reads any mesh input the floor plan takes (a `Scene`, a `trimesh.Trimesh` or a
`(vertices, faces)` pair; world frame, metres, Z up) into vertex and face arrays with per-face data
(areas, normals' z, height ranges) computed once; `cut_segments` slices it with the plane z = h into
world-frame segments and `trace_contours` joins segments that share end points into polylines.
`geometry.floorplan` runs them between finding the floor heights and rasterising.
"""
from __future__ import annotations

import numpy as np

from ..errors import MeshError

# ----------------------------------------------------------------------------- mesh input


class MeshFaces:
    """Vertex and face arrays of any accepted input, with per-face data computed once."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, name: str):
        self.name = name
        self.vertices = vertices                                     # (V, 3) world, m
        self.faces = faces                                           # (F, 3) int64
        self.tri = vertices[faces]                                   # (F, 3, 3)
        cross = np.cross(self.tri[:, 1] - self.tri[:, 0], self.tri[:, 2] - self.tri[:, 0])
        norm = np.linalg.norm(cross, axis=1)
        self.area = norm / 2                                         # (F,) m^2
        self.nz = cross[:, 2] / np.maximum(norm, 1e-300)             # (F,) z of the unit normal
        self.zmin = self.tri[:, :, 2].min(1)                         # (F,)
        self.zmax = self.tri[:, :, 2].max(1)
        self._cache: dict = {}

    @staticmethod
    def of(x) -> "MeshFaces":
        if isinstance(x, MeshFaces):
            return x
        name = "mesh"
        if hasattr(x, "parts"):  # a Scene: concatenate its parts without building a trimesh
            name = getattr(x, "name", name)
            if not x.parts:
                raise MeshError(f"scene {name!r} has no parts (an empty mesh); nothing to make a plan of")
            v, f = x.arrays()
        elif hasattr(x, "vertices") and hasattr(x, "faces"):
            v, f = np.asarray(x.vertices, float), np.asarray(x.faces, np.int64)
        elif isinstance(x, (tuple, list)) and len(x) == 2:
            v, f = np.asarray(x[0], float), np.asarray(x[1], np.int64)
        else:
            raise MeshError(f"expected a Scene, a trimesh.Trimesh or (vertices, faces), got {type(x).__name__}")
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise MeshError(f"mesh {name!r} needs vertices (V, 3) and faces (F, 3), got {v.shape} and {f.shape}")
        if len(f) == 0 or len(v) == 0:
            raise MeshError(f"mesh {name!r} is empty (no faces); nothing to make a plan of")
        if f.min() < 0 or f.max() >= len(v):
            raise MeshError(f"mesh {name!r} has face indices outside 0..{len(v) - 1}")
        if not np.isfinite(v).all():
            raise MeshError(f"mesh {name!r} has {int((~np.isfinite(v)).any(1).sum())} NaN or infinite "
                            "vertices; repair the mesh (e.g. trimesh's remove_infinite_values) first")
        return MeshFaces(v, f, name)

    def horizontal_mask(self, cfg) -> np.ndarray:
        """(F,) bool faces within `cfg.horizontal_tol_deg` (a FloorPlanConfig's) of horizontal, area > 0."""
        key = ("h", cfg.horizontal_tol_deg)
        if key not in self._cache:
            self._cache[key] = (np.abs(self.nz) >= np.cos(np.radians(cfg.horizontal_tol_deg))) & (self.area > 0)
        return self._cache[key]

    def horizontal(self, cfg) -> tuple[np.ndarray, np.ndarray]:
        """(H,) centroid heights (m) and (H,) areas (m^2) of the horizontal faces."""
        m = self.horizontal_mask(cfg)
        return self.tri[m][:, :, 2].mean(1), self.area[m]



# ----------------------------------------------------------------------------- 2. slicing


def cut_segments(mesh_or_scene, height: float) -> np.ndarray:
    """Intersect every face with the plane z = `height` (m): (S, 2, 2) segments, world (x, y), m.

    Vectorised: a face is cut when its vertices lie on both sides of the plane (a vertex exactly
    on the plane counts as above, so each cut face has exactly two crossing edges).
    """
    geo = MeshFaces.of(mesh_or_scene)
    near = (geo.zmin <= height) & (geo.zmax >= height)                # (F,) faces the plane can meet
    tri = geo.tri[near]                                              # (N, 3, 3)
    d = tri[:, :, 2] - height                                        # (N, 3) signed heights
    above = d >= 0
    cut = above.any(1) & ~above.all(1)
    tri, d, above = tri[cut], d[cut], above[cut]
    i, j = np.array([0, 1, 2]), np.array([1, 2, 0])                  # the three edges (i -> j)
    crosses = above[:, i] != above[:, j]                             # (N, 3), two True per row
    di, dj = d[:, i], d[:, j]
    t = di / np.where(crosses, di - dj, 1.0)                         # (N, 3) edge parameter of the crossing
    pts = tri[:, i, :2] + t[..., None] * (tri[:, j, :2] - tri[:, i, :2])  # (N, 3, 2)
    return pts[crosses].reshape(-1, 2, 2)                            # (N, 2, 2)


def segment_length_in_box(seg: np.ndarray, box) -> float:
    """Total length (m) of the segments (S, 2, 2) whose midpoints lie in box (x0, y0, x1, y1), world m."""
    if len(seg) == 0:
        return 0.0
    mid = seg.mean(1)
    inside = (mid[:, 0] >= box[0]) & (mid[:, 0] <= box[2]) & (mid[:, 1] >= box[1]) & (mid[:, 1] <= box[3])
    return float(np.linalg.norm(seg[inside, 1] - seg[inside, 0], axis=1).sum())


# ----------------------------------------------------------------------------- 3. contours


def trace_contours(segments: np.ndarray, tol: float = 1e-6) -> list[np.ndarray]:
    """Join segments that share end points into polylines (Alg. A1 line 7).

    segments: (S, 2, 2) world (x, y), m; end points closer than `tol` m are the same point.
    End points become graph nodes and segments edges; the graph's connected components (the
    breadth-first search of Alg. A1) are walked into chains that end where the graph branches
    or stops (degree != 2) or close on themselves.
    Returns a list of (K, 2) polylines, world (x, y), m; a closed one repeats its first point.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(segments) == 0:
        return []
    keys = np.round(segments.reshape(-1, 2) / tol).astype(np.int64)   # (2S, 2) quantised end points
    uniq, node = np.unique(keys, axis=0, return_inverse=True)
    node = node.reshape(-1, 2)                                        # (S, 2) node ids per segment
    node = node[node[:, 0] != node[:, 1]]                             # drop zero-length segments
    node = np.unique(np.sort(node, axis=1), axis=0)                   # a shared edge of two faces once
    pts = uniq * tol                                                  # (N, 2) node positions, m
    n = len(pts)
    adj = coo_matrix((np.ones(2 * len(node)), (node.ravel(), node[:, ::-1].ravel())), shape=(n, n)).tocsr()
    n_comp, comp = connected_components(adj, directed=False)         # (N,) component of each node
    deg = np.diff(adj.indptr)                                         # (N,) segments at each node
    # Chains start at dead ends and branches; a component with neither is a loop: start anywhere.
    starts = np.flatnonzero(deg != 2)
    loop = np.ones(n_comp, bool)
    loop[comp[starts]] = False
    first = np.unique(comp, return_index=True)[1]                     # (n_comp,) first node of each
    starts = np.concatenate([starts, first[loop]])
    starts = starts[np.argsort(comp[starts], kind="stable")]          # contours grouped by component
    used: set = set()
    out = []
    for s in starts.tolist():
        for t in adj.indices[adj.indptr[s]:adj.indptr[s + 1]].tolist():
            if (min(s, t), max(s, t)) not in used:
                out.append(pts[_walk(adj, deg, used, s, t)])
    return out


def _walk(adj, deg, used: set, s: int, t: int) -> list[int]:
    """Follow the chain s -> t -> ... until a branch, a dead end or back at s; marks edges used."""
    chain, prev, cur = [s, t], s, t
    used.add((min(s, t), max(s, t)))
    while deg[cur] == 2 and cur != s:
        nbrs = adj.indices[adj.indptr[cur]:adj.indptr[cur + 1]]
        nxt = int(nbrs[0] if nbrs[0] != prev else nbrs[1])
        e = (min(cur, nxt), max(cur, nxt))
        if e in used:
            break
        used.add(e)
        chain.append(nxt)
        prev, cur = cur, nxt
    return chain
