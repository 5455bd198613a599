"""The depth camera, one model for everyone who turns depth back into 3-D points.

The simulator renders with it (`sim.simulator.SimConfig.camera`), the A* + depth agent marks obstacles with it
(`evaluation.occupancy`) and the refiner builds its bird's-eye view with it (`models.bev`); models and
agents store a `Camera`, not the simulator's settings.

Frames and units: agent frame, x forward, y left, z up, metres; depth is metric *z-depth* (along the
viewing direction, not along the pixel's ray). Images are (H, W), row 0 at the top.

- `rays(H, W)`: (H, W, 3) per metre of depth: the point a pixel with depth d sees is d * ray, from the
  camera. These are the rays TinyRenderer samples: column c at c pixels from the left image edge and
  row r at r + 1 pixels from the top (measured; not the pixel centres). Another H x W than the
  camera's keeps its field of view (e.g. a policy's resized input).
- the **far-plane rule** `saw(depth)`: a pixel at the far plane saw nothing (depth is clipped to `far`);
  anything closer than far * (1 - 1e-4) is a surface.
- the **body band** `in_body(z)`: a point whose height above the floor lies in [agent_bottom, agent_top]
  (0.10-1.50 m, both ends included) is one the agent's cylinder would hit; the floor, rugs and what is
  above the agent's head are not.
- `obstacle_points(depth, max_range)`: the two rules together, the points an agent marks as obstacles (the
  A* + depth agent's and the seen check's grid, the refiner's depth memory).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .. import validate

FAR_TOLERANCE = 1e-4     # relative: depth within this of the far plane saw nothing


@dataclass(frozen=True)
class Camera:
    """A pinhole depth camera on the agent: image size, field of view, height, clipping, and the agent's body."""

    width: int = 96                  # image width, pixels
    height: int = 96                 # image height, pixels
    hfov_deg: float = 90.0           # horizontal field of view, degrees (vertical follows from the aspect)
    camera_height: float = 0.88      # camera above the level's floor, m
    near: float = 0.05               # near clipping plane, m
    far: float = 10.0                # far plane, m: depth is clipped to it
    agent_bottom: float = 0.10       # the body band above the floor, m: lowest point that counts as an obstacle
    agent_top: float = 1.50          # highest point that counts, m

    def __post_init__(self):
        validate.image_size("width", self.width)
        validate.image_size("height", self.height)
        validate.finite("hfov_deg", self.hfov_deg, above=0.0, maximum=179.0)
        validate.finite("camera_height", self.camera_height, minimum=0.0)
        validate.finite("near", self.near, above=0.0)
        validate.finite("far", self.far, above=self.near)
        validate.finite("agent_bottom", self.agent_bottom, minimum=0.0)
        validate.finite("agent_top", self.agent_top, above=self.agent_bottom)

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view, degrees, from the horizontal one and the aspect W/H."""
        half = math.atan(math.tan(math.radians(self.hfov_deg) / 2) * self.height / self.width)
        return math.degrees(2 * half)

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        """A camera from a dict of its fields; other keys (a stored `SimConfig`'s lighting, ...) are ignored."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in dict(d).items() if k in names})

    def to_dict(self) -> dict:
        return asdict(self)

    def rays(self, height: int | None = None, width: int | None = None) -> np.ndarray:
        """(H, W, 3) float64 ray per metre of z-depth, agent frame (module docstring); default the camera's size."""
        cam = self if (height or self.height, width or self.width) == (self.height, self.width) else replace(
            self, height=height, width=width)             # the same field of view at another resolution
        H, W = cam.height, cam.width
        th = math.tan(math.radians(cam.hfov_deg) / 2)
        tv = math.tan(math.radians(cam.vfov_deg) / 2)     # square pixels: the vertical fov follows from the aspect
        left = (1.0 - np.arange(W) / (W / 2)) * th        # (W,)
        up = (1.0 - (np.arange(H) + 1.0) / (H / 2)) * tv  # (H,)
        rays = np.ones((H, W, 3))
        rays[..., 1] = left[None, :]
        rays[..., 2] = up[:, None]
        return rays

    def saw(self, depth):
        """Bool mask (numpy or torch, depth's shape): pixels that saw a surface (not the far plane)."""
        return depth < self.far * (1 - FAR_TOLERANCE)

    def in_body(self, z):
        """Bool mask (numpy or torch): heights above the floor (m) inside the agent's body band."""
        return (z >= self.agent_bottom) & (z <= self.agent_top)

    def obstacle_points(self, depth, max_range: float = 5.0) -> np.ndarray:
        """(M, 2) agent-frame (x, y) metres of the points of a depth image (H, W) metres that would touch the agent's
        body: seen (`saw`), closer than `max_range` and inside the body band (`in_body`)."""
        d = np.asarray(depth, float)
        pts = d[..., None] * self.rays(*d.shape)                          # (H, W, 3) from the camera, metres
        keep = self.saw(d) & (d < max_range) & self.in_body(self.camera_height + pts[..., 2])
        return pts[keep][:, :2]


def as_camera(camera) -> Camera:
    """A `Camera` from a Camera, anything with a `.camera` (a `SimConfig`), or None (the default camera)."""
    if camera is None:
        return Camera()
    if isinstance(camera, Camera):
        return camera
    return camera.camera
