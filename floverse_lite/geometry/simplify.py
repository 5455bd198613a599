"""A lighter copy of a large mesh for the simulator to draw (quadric edge-collapse decimation).

The CPU renderer's cost follows the triangles it transforms (about 31 ms a
frame at 96 x 96 for the 146k-face real house), so a scan of millions of faces
renders too slowly to collect episodes. `simplify_parts` decimates each part
with trimesh's quadric decimation (Garland and Heckbert's error quadrics, via
the `fast-simplification` package) to a share of a total face budget. Only the
drawn mesh is replaced (`Scene.render_parts`): floor plans, navigable maps,
object goals and collisions keep the full mesh, so maps and expert paths do
not move with the simplification; RGB-D frames show the lighter surface
(coarse pieces, walls and floor slabs of a CAD model, are kept as they are;
fine detail, small curved furniture and thin panels, loses first).
"""
from __future__ import annotations

import numpy as np

from .sceneio import Part

KEEP_FACES = 100       # connected pieces this small are kept as they are: decimating a box-like wall
#                        or a floor sheet of a few faces caves it in (the decimation does not hold open
#                        borders: one collapse on the real house's 8-face floor took 59 of its 189 m^2),
#                        and such pieces cost the renderer next to nothing
COARSE_AREA = 0.005    # m^2: a piece whose median face is this large is already coarse (walls, floors,
#                        cabinets of a CAD model) and is kept; the fine detail of furniture and scans is not


def simplify_parts(parts: list[Part], max_faces: int) -> list[Part]:
    """Parts decimated so that they hold about `max_faces` faces in all (never more faces than before).

    Each part's coincident vertices are merged and it is cut into connected pieces; pieces of at
    most KEEP_FACES faces or of median face area at least COARSE_AREA are kept, and the rest of
    the budget is shared among the other pieces by their face counts (each keeps at least
    KEEP_FACES). The decimation may stop above a
    piece's target where it cannot collapse further, and the kept pieces may exceed the budget
    on their own, so the total is approximate. Names, kinds, colours and object ids stay, so
    segmentation is unchanged. Vertices: world frame, metres, as the input. Deterministic.
    """
    if max_faces < 1:
        raise ValueError(f"max_faces must be a positive face count, not {max_faces}")
    total = sum(len(p.faces) for p in parts)
    if total <= max_faces:
        return list(parts)
    pieces = [_pieces(p) for p in parts]       # per part: (small pieces' mesh or None, [large pieces])
    small = sum(len(s.faces) for s, _ in pieces if s is not None)
    share = max(max_faces - small, 0) / max(total - small, 1)
    out = []
    for p, (keep, large) in zip(parts, pieces):
        if not large:
            out.append(p)
            continue
        meshes = [keep] if keep is not None else []
        for m in large:
            target = max(KEEP_FACES, int(round(len(m.faces) * share)))
            s = m.simplify_quadric_decimation(face_count=target) if len(m.faces) > target else m
            meshes.append(s if 0 < len(s.faces) < len(m.faces) else m)
        v, f = _concatenate(meshes)
        out.append(Part(p.name, p.kind, v, f, p.color.copy(), p.object_id) if len(f) < len(p.faces) else p)
    return out


def _pieces(part: Part):  # -> (trimesh.Trimesh | None, list[trimesh.Trimesh])
    """(one mesh of the part's connected pieces that are kept, or None; [each piece to decimate])."""
    import trimesh

    m = trimesh.Trimesh(np.asarray(part.vertices, float), np.asarray(part.faces, np.int64), process=True)
    if len(m.faces) <= KEEP_FACES:
        return m, []
    labels = trimesh.graph.connected_component_labels(m.face_adjacency, node_count=len(m.faces))
    sizes = np.bincount(labels)
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    area = m.area_faces[order]
    median = np.array([np.median(area[a:a + n]) for a, n in zip(starts, sizes)])
    decimate = (sizes > KEEP_FACES) & (median < COARSE_AREA)
    big = np.flatnonzero(decimate)
    small_faces = np.flatnonzero(~decimate[labels])
    keep = m.submesh([small_faces], append=True) if len(small_faces) else None
    return keep, [m.submesh([np.flatnonzero(labels == k)], append=True) for k in big]


def _concatenate(meshes) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (F, 3) int64 faces of several meshes as one."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    v = np.concatenate([np.asarray(m.vertices, float) for m in meshes])
    f = np.concatenate([np.asarray(m.faces, np.int64) + o for m, o in zip(meshes, offsets)])
    return v, f
