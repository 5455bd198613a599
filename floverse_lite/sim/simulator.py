"""A small CPU simulator: RGB-D and segmentation views and agent collisions in a Scene (paper §3.3, §4).

The paper records "the agent's pose and RGBD observations" at every expert
waypoint (§3.3) and counts collisions during evaluation (§4, §6). This module
does both for any kit `Scene` (generated apartments or a real mesh loaded with
`floverse_lite.geometry.meshfile.load_mesh`) with pybullet in DIRECT mode, rendering
on the CPU with its TinyRenderer:

- `Simulator.render(x, y, yaw)` -> `Observation(rgb, depth, seg)` from a
  camera `camera_height` (0.88 m) above the level's floor, looking
  horizontally along `yaw`, with a 90 degree horizontal field of view.
- `Simulator.collides(x, y)` tests the agent, an upright cylinder of radius
  0.18 m, against the scene; `Simulator.motion_collides(xy0, xy1)` tests the
  straight motion between two positions by sampling poses every few cm.

Frames and units. Poses are world (x, y) in metres and yaw in radians,
counter-clockwise from +x. Images are (H, W) with row 0 at the top and column
0 on the left of the view. `depth` is metric *z-depth* (distance along the
viewing direction, not along the pixel's ray), float32 metres, recovered from
the depth buffer d in [0, 1] as far*near / (far - (far - near)*d); anything
farther than `far` (or nothing at all) reads `far`. `seg` is int32: the
`object_id` of the scene part seen at the pixel (an index into
`scene.objects`), -1 for parts without one and for background. Generated
apartments give structure (walls, lintels, slabs) -1; a real mesh loaded with
an object list links whatever that list names, structural nodes included.
`Simulator.pixel_rays()` gives each pixel's viewing ray (TinyRenderer samples
pixel corners, not centres), to turn depth back into 3-D points exactly.

Appearance. A part is drawn in its colour, multiplied by its texture when it
has one (`Part.texture`, varied apartments; texture coordinates are a box
projection of world metres, `texture_scale` metres per image), and lit by the
scene's own light (`scene.meta["lighting"]`) when it has one, else by the
config's fixed light. Textures change only RGB, never depth or segmentation.

The agent's cylinder spans `agent_bottom` to `agent_top` above the floor. Its
bottom is kept 0.10 m *above* the floor so that the floor itself (and thin
rugs or sills) never counts as a collision; its top (1.5 m) stays below door
lintels (2.0 m). Scene parts are concave triangle meshes
(GEOM_FORCE_CONCAVE_TRIMESH), so a room is hollow: the agent standing in it is
free, and touching any surface is a collision. Because a mesh is a surface,
an agent placed wholly *inside* a closed object that it does not touch is not
reported; a motion from a free pose into such an object always is.

Speed. TinyRenderer's cost grows with the triangles it transforms and the
pixels it fills, not with what is visible. The simulator therefore splits
large parts into spatial chunks and, before each frame, hides (alpha 0, which
TinyRenderer skips) every chunk whose bounding box lies wholly outside the
view frustum. That changes nothing in the images and helps most on big
meshes (see `python -m floverse_lite.bench render`). Parts of any size work:
they are cut into pieces below pybullet's 131,072 vertices a shape
(`floverse_lite.sim.meshsplit`). A scene with `render_parts` (a simplified copy,
`import --simplify`) is drawn from those; collisions always use `parts`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..geometry.camera import Camera, as_camera
from ..geometry.sceneio import Scene
from .meshsplit import MAX_VERTICES, split_mesh, split_triangles


@dataclass(frozen=True)
class SimConfig:
    """Camera, lighting and agent body of the simulator.

    The paper gives no camera or agent numbers (its scenes are rendered in
    the Gibson simulator); the defaults are Habitat's PointNav ones (0.88 m
    camera, 0.18 m agent radius, 90 degree hfov) at the kit's 96 x 96 pixels.
    """

    width: int = 96                  # image width, pixels
    height: int = 96                 # image height, pixels
    hfov_deg: float = 90.0           # horizontal field of view, degrees (vertical follows from the aspect)
    camera_height: float = 0.88      # camera above the level's floor, m
    near: float = 0.05               # near clipping plane, m
    far: float = 10.0                # far plane, m: depth is clipped to it, nothing beyond is drawn
    agent_radius: float = 0.18       # collision cylinder radius, m
    agent_bottom: float = 0.10       # cylinder bottom above the floor, m (> 0: the floor is no collision)
    agent_top: float = 1.50          # cylinder top above the floor, m (< door lintels)
    segmentation: bool = True        # render the segmentation image (render(..., segmentation=) overrides)
    light_direction: tuple[float, float, float] = (0.3, 0.4, 1.0)  # towards the light, world frame (fixed)
    ambient: float = 0.6             # TinyRenderer's ambient coefficient
    diffuse: float = 0.4             # diffuse coefficient (no specular: colours stay flat and predictable)
    scene_lighting: bool = True      # a scene's own light (meta["lighting"], varied apartments) replaces
                                     # the three above
    chunk_size: float = 2.0          # parts larger than this (m, in x or y) are split for culling; 0 = never
    cull: bool = True                # hide chunks outside the view frustum before rendering
    double_sided: bool = False       # also draw triangles from behind (for meshes with open or mis-wound
                                     # surfaces; TinyRenderer culls back faces; doubles the triangles)

    def __post_init__(self):
        from .. import validate

        validate.image_size("width", self.width)
        validate.image_size("height", self.height)
        validate.finite("hfov_deg", self.hfov_deg, above=0.0, maximum=179.0)
        validate.finite("near", self.near, above=0.0)
        validate.finite("far", self.far, above=self.near)
        for name in ("camera_height", "agent_radius", "agent_bottom", "agent_top", "ambient", "diffuse",
                     "chunk_size"):
            validate.finite(name, getattr(self, name), minimum=0.0)
        validate.finite("agent_top", self.agent_top, above=self.agent_bottom)

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view, degrees, from the horizontal one and the aspect W/H."""
        return self.camera.vfov_deg

    @property
    def camera(self) -> Camera:
        """The depth camera and body band of these settings (`geometry.camera`: rays, far plane, band)."""
        return Camera(self.width, self.height, self.hfov_deg, self.camera_height, self.near, self.far,
                      self.agent_bottom, self.agent_top)


@dataclass(frozen=True)
class Observation:
    """One camera view at pose (x, y, yaw), world frame.

    rgb: (H, W, 3) uint8. depth: (H, W) float32 metric z-depth, metres, in [near, far].
    seg: (H, W) int32 object id per pixel (-1: part without object id, or background), or None
        when not rendered.
    """

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray | None
    pose: tuple[float, float, float]


@dataclass(frozen=True)
class MotionCheck:
    """Result of `Simulator.motion_collides` for a straight motion xy0 -> xy1 (world, metres).

    collided: some sampled pose on the way collides (xy0 included).
    free_fraction: fraction of the motion (0..1) up to the last collision-free sample
        before the first colliding one (1.0 when nothing collides; 0.0 when xy0 itself collides).
    stop_xy: (2,) world position of that last free sample (where a blocked agent stops).
    """

    collided: bool
    free_fraction: float
    stop_xy: np.ndarray


class Simulator:
    """pybullet scene of one `Scene` level: render views and test agent collisions.

    scene: any kit Scene (world frame, metres, Z up). level: which floor the
    agent is on; its floor height is `level_height` when given, else
    `scene.levels[level]`, else estimated by `floverse_lite.geometry.floorplan.estimate_levels`.
    Each Simulator owns one pybullet DIRECT client, so several can coexist;
    call `close()` or use it as a context manager.
    """

    def __init__(self, scene: Scene, config: SimConfig | None = None, level: int = 0,
                 level_height: float | None = None):
        pybullet = import_pybullet()
        self.config = cfg = config or SimConfig()
        if cfg.agent_top <= cfg.agent_bottom or cfg.agent_bottom <= 0:
            raise ValueError(f"agent cylinder needs 0 < agent_bottom < agent_top, got "
                             f"{cfg.agent_bottom} and {cfg.agent_top}")
        if not scene.parts:
            raise SceneError(f"scene {scene.name!r} has no parts to simulate")
        self.scene = scene
        self.level = level
        self.floor_z = float(level_height) if level_height is not None else _level_height(scene, level)
        self._light = _lighting(scene, cfg)
        self._p = pybullet
        self._cid = pybullet.connect(pybullet.DIRECT)
        self._closed = False
        try:
            self._build()
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------------- rendering

    def render(self, x: float, y: float, yaw: float, segmentation: bool | None = None) -> Observation:
        """RGB, depth and segmentation seen from world pose (x, y, yaw) (see the module docstring)."""
        p, cfg = self._p, self.config
        seg_on = cfg.segmentation if segmentation is None else segmentation
        eye = np.array([x, y, self.floor_z + cfg.camera_height])
        if cfg.cull:
            self._show(self._in_frustum(eye, yaw))
        view = p.computeViewMatrix(eye.tolist(), (eye + [math.cos(yaw), math.sin(yaw), 0.0]).tolist(),
                                   [0.0, 0.0, 1.0], physicsClientId=self._cid)
        flags = 0 if seg_on else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, zbuf, seg = p.getCameraImage(
            cfg.width, cfg.height, view, self._proj, renderer=p.ER_TINY_RENDERER, flags=flags, shadow=0,
            lightSpecularCoeff=0.0, physicsClientId=self._cid, **self._light)
        rgb = np.asarray(rgba, np.uint8).reshape(cfg.height, cfg.width, 4)[..., :3].copy()  # (H, W, 3)
        d = np.asarray(zbuf, np.float32).reshape(cfg.height, cfg.width)                    # (H, W) in [0, 1]
        depth = cfg.far * cfg.near / (cfg.far - (cfg.far - cfg.near) * d)                  # (H, W) metres
        depth = np.clip(depth, cfg.near, cfg.far).astype(np.float32)
        ids = None
        if seg_on:
            body = np.asarray(seg, np.int64).reshape(cfg.height, cfg.width)                 # -1 = background
            ids = self._seg_lut[body + 1]                                                  # (H, W) int32
        return Observation(rgb, depth, ids, (float(x), float(y), float(yaw)))

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) float64 direction of each pixel per metre of depth, agent frame (see `pixel_rays`)."""
        return pixel_rays(self.config)

    # ------------------------------------------------------------------------- collisions

    def collides(self, x: float, y: float) -> bool:
        """True when the agent cylinder at world (x, y) touches or overlaps scene geometry."""
        p, cfg = self._p, self.config
        zc = self.floor_z + (cfg.agent_bottom + cfg.agent_top) / 2
        p.resetBasePositionAndOrientation(self._agent, [x, y, zc], [0, 0, 0, 1], physicsClientId=self._cid)
        # Broad phase: bodies whose boxes meet the cylinder's box; narrow phase: exact contact test.
        r = cfg.agent_radius + 1e-3
        lo = [x - r, y - r, self.floor_z + cfg.agent_bottom - 1e-3]
        hi = [x + r, y + r, self.floor_z + cfg.agent_top + 1e-3]
        for uid, _ in p.getOverlappingObjects(lo, hi, physicsClientId=self._cid) or ():
            if uid != self._agent and p.getClosestPoints(self._agent, uid, 0.0, physicsClientId=self._cid):
                return True
        return False

    def motion_collides(self, xy0, xy1, step: float = 0.05) -> MotionCheck:
        """Test the straight motion xy0 -> xy1 (world, metres) by sampling poses at most `step` apart.

        Both ends are tested. With `step` (0.05 m) well under the agent's
        diameter (0.36 m) a wall of any thickness cannot slip between two samples.
        """
        a, b = np.asarray(xy0, float), np.asarray(xy1, float)
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        fractions = np.linspace(0.0, 1.0, n + 1)
        for k, f in enumerate(fractions):
            q = a + f * (b - a)
            if self.collides(q[0], q[1]):
                last = fractions[k - 1] if k > 0 else 0.0
                return MotionCheck(True, float(last), a + last * (b - a))
        return MotionCheck(False, 1.0, b.copy())

    # ------------------------------------------------------------------------- lifetime

    def close(self) -> None:
        """Disconnect the pybullet client (safe to call twice)."""
        if not self._closed:
            self._closed = True
            try:
                self._p.disconnect(physicsClientId=self._cid)
            except Exception:  # already gone (e.g. at interpreter exit)
                pass

    def __enter__(self) -> "Simulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        if hasattr(self, "_closed"):
            self.close()

    @property
    def n_chunks(self) -> int:
        """How many visual bodies (part chunks) the scene was split into."""
        return len(self._chunk_ids)

    # ------------------------------------------------------------------------- building the world

    def _build(self) -> None:
        p, cfg, cid = self._p, self.config, self._cid
        self._proj = p.computeProjectionMatrixFOV(cfg.vfov_deg, cfg.width / cfg.height, cfg.near, cfg.far,
                                                  physicsClientId=cid)
        chunk_ids, corners, colors, lut = [], [], [], {}
        textures = _load_textures(p, self.scene.parts, cid)   # id(image) -> pybullet texture id
        for part in self.scene.parts:
            if len(part.faces) == 0:
                continue
            # Collision: the part as static concave triangle meshes, cut into pieces pybullet accepts.
            for v, f in split_mesh(part.vertices, part.faces):
                col = p.createCollisionShape(p.GEOM_MESH, vertices=v.tolist(), indices=f.ravel().astype(int).tolist(),
                                             flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid)
                if col < 0:
                    raise SceneError(f"pybullet could not build a collision mesh for part {part.name!r}")
                p.createMultiBody(0, col, -1, physicsClientId=cid)
        # Drawn: the scene's simplified copy when it has one (`import --simplify`), else its parts.
        limit = MAX_VERTICES // (6 if cfg.double_sided else 3)   # triangles per visual shape
        for part in self.scene.render_parts or self.scene.parts:
            if len(part.faces) == 0:
                continue
            rgba = (np.asarray(part.color, float) / 255.0).tolist()
            # Visual: one body per chunk, flat-shaded (each triangle its own 3 vertices and normal).
            for tri in (t for c in _chunks(part.vertices[part.faces], cfg.chunk_size)   # (n, 3, 3) world
                        for t in split_triangles(c, limit)):
                nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
                length = np.linalg.norm(nrm, axis=1, keepdims=True)
                keep = length[:, 0] > 0
                if not keep.any():
                    continue
                tri, nrm = tri[keep], nrm[keep] / length[keep]                # (n, 3, 3), (n, 3)
                if cfg.double_sided:   # a reversed copy of every triangle faces the other way
                    tri, nrm = np.concatenate([tri, tri[:, ::-1]]), np.concatenate([nrm, -nrm])
                textured = {} if part.texture is None else {"uvs": _box_uvs(tri, nrm, part.texture_scale)}
                nrm = np.repeat(nrm, 3, axis=0)                               # (n*3, 3) per vertex
                vis = p.createVisualShape(p.GEOM_MESH, vertices=tri.reshape(-1, 3).tolist(),
                                          indices=list(range(3 * len(tri))), normals=nrm.tolist(),
                                          rgbaColor=rgba, physicsClientId=cid, **textured)
                if vis < 0:
                    raise SceneError(f"pybullet could not build a visual mesh for part {part.name!r}")
                uid = p.createMultiBody(0, -1, vis, physicsClientId=cid)
                if textured:
                    p.changeVisualShape(uid, -1, textureUniqueId=textures[id(part.texture)], physicsClientId=cid)
                chunk_ids.append(uid)
                lo, hi = tri.reshape(-1, 3).min(0), tri.reshape(-1, 3).max(0)
                corners.append(np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                         for z in (lo[2], hi[2])]))
                colors.append(rgba)
                lut[uid] = int(part.object_id)
        if not chunk_ids:
            raise SceneError(f"scene {self.scene.name!r} has no non-degenerate triangles to render")
        self._chunk_ids = chunk_ids
        self._corners = np.stack(corners)                  # (C, 8, 3) chunk box corners, world
        self._colors = colors                              # C x RGBA in [0, 1]
        self._shown = np.ones(len(chunk_ids), bool)        # which chunks are visible now
        self._seg_lut = np.full(max(lut) + 2, -1, np.int32)  # body uid + 1 -> object id
        for uid, oid in lut.items():
            self._seg_lut[uid + 1] = oid
        body = p.createCollisionShape(p.GEOM_CYLINDER, radius=cfg.agent_radius,
                                      height=cfg.agent_top - cfg.agent_bottom, physicsClientId=cid)
        self._agent = p.createMultiBody(0, body, -1, basePosition=[0, 0, -100.0], physicsClientId=cid)
        # pybullet draws a collision-only primitive with a default look; alpha 0 keeps the agent unseen.
        p.changeVisualShape(self._agent, -1, rgbaColor=[0, 0, 0, 0], physicsClientId=cid)

    def _in_frustum(self, eye: np.ndarray, yaw: float) -> np.ndarray:
        """(C,) bool: chunks whose box may meet the view frustum (exact test against its 5 planes + far)."""
        cfg = self.config
        rel = self._corners - eye                                         # (C, 8, 3)
        fwd = rel[..., 0] * math.cos(yaw) + rel[..., 1] * math.sin(yaw)   # along the view, m
        left = -rel[..., 0] * math.sin(yaw) + rel[..., 1] * math.cos(yaw)
        up = rel[..., 2]
        th = math.tan(math.radians(cfg.hfov_deg) / 2) * 1.01              # 1 % slack: never cull a border pixel
        tv = math.tan(math.radians(cfg.vfov_deg) / 2) * 1.01
        outside = ((fwd < cfg.near * 0.5).all(1) | (fwd > cfg.far).all(1)
                   | (left > th * fwd).all(1) | (left < -th * fwd).all(1)
                   | (up > tv * fwd).all(1) | (up < -tv * fwd).all(1))
        return ~outside

    def _show(self, visible: np.ndarray) -> None:
        """Set chunk visibility, touching only the chunks that change."""
        p = self._p
        for k in np.flatnonzero(visible != self._shown):
            rgba = self._colors[k] if visible[k] else [0.0, 0.0, 0.0, 0.0]
            p.changeVisualShape(self._chunk_ids[k], -1, rgbaColor=rgba, physicsClientId=self._cid)
        self._shown = visible.copy()


def pixel_rays(config) -> np.ndarray:
    """(H, W, 3) float64 direction of each pixel per metre of depth, agent frame (x forward, y left, z up):
    `geometry.camera.Camera.rays` of the config's camera (a SimConfig or a Camera). A pixel with depth d
    sees the point camera + d * pixel_rays(config)[r, c]; no pybullet needed."""
    return as_camera(config).rays()


def import_pybullet():
    """Import pybullet without the build-time banner its C code prints to stderr on first import."""
    import sys

    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    import ctypes
    import os

    sys.stderr.flush()
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet
        ctypes.CDLL(None).fflush(None)   # flush C's buffers while stderr still points at /dev/null
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


def _chunks(tri: np.ndarray, size: float):
    """Split (F, 3, 3) triangles into groups on a `size` m grid of their centroids (x, y); yields (n, 3, 3)."""
    lo, hi = tri.reshape(-1, 3).min(0), tri.reshape(-1, 3).max(0)
    if size <= 0 or max(hi[0] - lo[0], hi[1] - lo[1]) <= size:
        yield tri
        return
    cell = np.floor((tri.mean(1)[:, :2] - lo[:2]) / size).astype(np.int64)   # (F, 2)
    key = cell[:, 0] * 100003 + cell[:, 1]
    order = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.diff(key[order])) + 1
    for idx in np.split(order, bounds):
        yield tri[idx]


def _lighting(scene: Scene, cfg: SimConfig) -> dict:
    """getCameraImage's light arguments: the scene's `meta["lighting"]` when it has one and
    `cfg.scene_lighting`, else the config's fixed light (white)."""
    light = scene.meta.get("lighting") if cfg.scene_lighting else None
    if light is None:
        return {"lightDirection": list(cfg.light_direction), "lightColor": [1.0, 1.0, 1.0],
                "lightAmbientCoeff": cfg.ambient, "lightDiffuseCoeff": cfg.diffuse}
    try:
        out = {"lightDirection": [float(v) for v in light["direction"]],
               "lightColor": [float(v) for v in light.get("color", (1.0, 1.0, 1.0))],
               "lightAmbientCoeff": float(light["ambient"]), "lightDiffuseCoeff": float(light["diffuse"])}
    except (AttributeError, KeyError, TypeError, ValueError) as e:
        raise SceneError(f"scene {scene.name!r} has a malformed meta['lighting'] {light!r} ({e}); it needs "
                         "direction [x, y, z], ambient, diffuse and optionally color [r, g, b]") from e
    if len(out["lightDirection"]) != 3 or len(out["lightColor"]) != 3:
        raise SceneError(f"scene {scene.name!r}: meta['lighting'] direction and color need 3 numbers each")
    return out


def _load_textures(p, parts, cid) -> dict[int, int]:
    """Load each distinct part texture into pybullet once (it reads images from files); {id(image): texture id}."""
    import os
    import tempfile

    import cv2

    out: dict[int, int] = {}
    if all(part.texture is None for part in parts):
        return out
    with tempfile.TemporaryDirectory(prefix="floverse_tex_") as tmp:
        for part in parts:
            if part.texture is None or id(part.texture) in out:
                continue
            shape = np.shape(part.texture)
            if len(shape) != 3 or shape[2] not in (3, 4) or min(shape[:2]) < 1:
                raise SceneError(f"the texture of part {part.name!r} has shape {shape}; it must be an (H, W, 3) "
                                 "RGB image")
            path = os.path.join(tmp, f"{len(out)}.png")
            if not cv2.imwrite(path, np.ascontiguousarray(np.asarray(part.texture, np.uint8)[..., 2::-1])):
                raise SceneError(f"the texture of part {part.name!r} could not be written as an image")
            tex = p.loadTexture(path, physicsClientId=cid)
            if tex < 0:
                raise SceneError(f"pybullet could not load the texture of part {part.name!r}")
            out[id(part.texture)] = tex
    return out


def _box_uvs(tri: np.ndarray, nrm: np.ndarray, scale: float) -> list:
    """Texture coordinates of (n, 3, 3) world triangles with unit normals (n, 3): a box projection.

    Each triangle is projected along the world axis nearest its normal (floors and ceilings
    onto x, y; walls onto their horizontal axis and z), in units of `scale` metres per image;
    returns (n*3) [u, v] pairs.
    """
    axis = np.abs(nrm).argmax(1)                                     # (n,) 0: x, 1: y, 2: z
    plane = np.array([[1, 2], [0, 2], [0, 1]])[axis]                 # (n, 2) the two axes kept
    uv = np.take_along_axis(tri, np.repeat(plane[:, None, :], 3, axis=1), axis=2) / scale   # (n, 3, 2)
    return uv.reshape(-1, 2).tolist()


def _level_height(scene: Scene, level: int) -> float:
    """Floor height (m, world z) of `level`: from the scene's annotations, else estimated from its mesh."""
    if scene.levels:
        if not 0 <= level < len(scene.levels):
            raise SceneError(f"scene {scene.name!r} has levels {scene.levels}; level {level} does not exist")
        return float(scene.levels[level])
    from ..geometry.floorplan import estimate_levels

    levels = estimate_levels(scene)
    if not 0 <= level < len(levels):
        raise SceneError(f"scene {scene.name!r}: {len(levels)} floor(s) were found in its mesh; "
                         f"level {level} does not exist (pass level_height= to choose it yourself)")
    return float(levels[level].height)
