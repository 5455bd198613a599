"""Where was the goal image taken? ORB features matched to the current view, and the goal camera's pose.

The explorer's image-goal stop (`evaluation.explorer`) uses no privileged input: it matches the goal
image it was given against the RGB it sees, and places the goal camera with the depth it sees.

1. Features (`features`): ORB keypoints and binary descriptors (OpenCV) of the grey image, upsampled
   by `upsample` first (the kit's 96 px views hold few corners; upsampling finds more of them, it adds
   no information).
2. Matches (`GoalMatcher.match`): each goal descriptor's two nearest current descriptors (Hamming
   distance), kept when the nearest is clearly nearer than the second (Lowe's ratio test, `ratio`).
3. Geometry (`locate_goal`): each matched current keypoint has a depth, so a 3-D point in the world
   (the believed pose, the camera model of `geometry.camera`); the goal camera is the kit's camera
   (same height, level, same field of view), so its pose has three unknowns (x, y, yaw). A RANSAC over
   pairs of matches (each pair fixes a pose when both points lie off the horizon: the row of a point of
   known height gives its forward distance) keeps the pose that reprojects most matches within
   `pixel_error` pixels of where the goal image shows them, refined by least squares on those inliers.
   A match is accepted with at least `min_inliers` inliers (`GoalEstimate.inliers`).

Pixel convention: the kit's rays (`Camera.rays`): column c looks at left/forward = (1 - c / (W/2)) tan(hfov/2),
row r at up/forward = (1 - (r + 1) / (H/2)) tan(vfov/2); OpenCV keypoint coordinates (x, y) are (c, r).
Frames: world metres, yaw counter-clockwise from +x; heights relative to the camera.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.camera import as_camera
from ..geometry.frames import to_world_frame, wrap_angle


@dataclass(frozen=True)
class GoalEstimate:
    """The goal camera's estimated world pose (3,) [x, y, yaw] and how many matches agree with it."""

    pose: np.ndarray
    inliers: int
    matches: int


def features(rgb: np.ndarray, upsample: float = 2.0, n: int = 500):
    """(keypoints [(x, y) in the image's own pixels], descriptors (K, 32) uint8 or None) of an RGB image."""
    import cv2

    grey = cv2.cvtColor(np.ascontiguousarray(rgb, np.uint8), cv2.COLOR_RGB2GRAY)
    if upsample != 1:
        grey = cv2.resize(grey, None, fx=upsample, fy=upsample, interpolation=cv2.INTER_LINEAR)
    orb = cv2.ORB_create(nfeatures=n, fastThreshold=7, edgeThreshold=15, patchSize=15)
    kp, desc = orb.detectAndCompute(grey, None)
    xy = np.array([k.pt for k in kp], float).reshape(-1, 2) / upsample
    return xy, desc


class GoalMatcher:
    """The goal image's features, matched to views one after another (see the module docstring).

    goal_rgb: (H, W, 3) uint8; camera: the agent's camera (`SimConfig` or `Camera`; the goal image is
    taken with the same one). ratio: Lowe's ratio; min_inliers: matches a pose must explain;
    pixel_error: reprojection tolerance in the image's pixels.
    """

    def __init__(self, goal_rgb: np.ndarray, camera, upsample: float = 2.0, ratio: float = 0.8,
                 min_inliers: int = 10, pixel_error: float = 2.0, seed: int = 0):
        self.camera = as_camera(camera)
        self.shape = goal_rgb.shape[:2]
        self.upsample, self.ratio = upsample, ratio
        self.min_inliers, self.pixel_error = min_inliers, pixel_error
        self.goal_xy, self.goal_desc = features(goal_rgb, upsample)
        self.rng = np.random.default_rng(seed)

    def match(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(goal keypoints (M, 2), current keypoints (M, 2)): the matches that pass the ratio test."""
        import cv2

        xy, desc = features(rgb, self.upsample)
        if self.goal_desc is None or desc is None or len(desc) < 2 or len(self.goal_desc) < 2:
            return np.zeros((0, 2)), np.zeros((0, 2))
        pairs = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(self.goal_desc, desc, k=2)
        good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < self.ratio * p[1].distance]
        return (self.goal_xy[[g.queryIdx for g in good]].reshape(-1, 2),
                xy[[g.trainIdx for g in good]].reshape(-1, 2))

    def locate(self, rgb: np.ndarray, depth: np.ndarray, pose) -> GoalEstimate | None:
        """The goal camera's pose from the current view (rgb (H, W, 3), depth (H, W) m, believed pose (3,)),
        or None when fewer than `min_inliers` matches agree on one."""
        goal_px, cur_px = self.match(rgb)
        if len(goal_px) < self.min_inliers:
            return None
        H, W = depth.shape
        r = np.clip(np.round(cur_px[:, 1]).astype(int), 0, H - 1)
        c = np.clip(np.round(cur_px[:, 0]).astype(int), 0, W - 1)
        d = np.asarray(depth, float)[r, c]
        ok = self.camera.saw(d) & (d > 0.2)
        pts = d[ok, None] * self.camera.rays(H, W)[r[ok], c[ok]]              # (M, 3) agent frame
        world = np.column_stack([to_world_frame(pts[:, :2], np.asarray(pose, float)), pts[:, 2]])
        est = locate_goal(world, goal_px[ok], self.camera, self.shape, self.pixel_error, self.rng)
        if est is None or est.inliers < self.min_inliers:
            return None
        return GoalEstimate(est.pose, est.inliers, len(goal_px))


def _intrinsics(camera, shape) -> tuple[float, float, float, float]:
    """(tan(hfov/2) per half width, tan(vfov/2) per half height, W/2, H/2) of the kit's camera at `shape`."""
    H, W = shape
    th = math.tan(math.radians(camera.hfov_deg) / 2)
    tv = th * H / W                                    # square pixels
    return th / (W / 2), tv / (H / 2), W / 2, H / 2


def project(world: np.ndarray, pose: np.ndarray, camera, shape) -> tuple[np.ndarray, np.ndarray]:
    """((M, 2) pixel (x, y) of world points (M, 3) [x, y, height above the camera] seen by the kit's camera at
    `pose` (3,), (M,) their forward distance, m; only points with forward > 0 are meaningful)."""
    kx, ky, cx, cy = _intrinsics(camera, shape)
    dx, dy = world[:, 0] - pose[0], world[:, 1] - pose[1]
    cs, sn = math.cos(pose[2]), math.sin(pose[2])
    fwd, left = cs * dx + sn * dy, -sn * dx + cs * dy
    f = np.where(fwd > 1e-3, fwd, 1e-3)
    return np.column_stack([cx * (1 - left / f / (kx * cx)), cy * (1 - world[:, 2] / f / (ky * cy)) - 1]), fwd


def locate_goal(world: np.ndarray, goal_px: np.ndarray, camera, shape, pixel_error: float = 2.0,
                rng: np.random.Generator | None = None, tries: int = 300) -> GoalEstimate | None:
    """The pose (x, y, yaw) of the kit's camera that sees world points (M, 3) [x, y, height above the camera]
    at goal-image pixels (M, 2), by RANSAC over pairs and a least-squares refinement; None without a pose
    that explains at least 3 points. shape: the goal image's (H, W)."""
    from scipy.optimize import least_squares

    M = len(world)
    if M < 3:
        return None
    rng = rng or np.random.default_rng(0)
    kx, ky, cx, cy = _intrinsics(camera, shape)
    a = (1 - goal_px[:, 0] / cx) * kx * cx                  # left / forward
    b = (1 - (goal_px[:, 1] + 1) / cy) * ky * cy            # up / forward
    usable = np.flatnonzero(np.abs(b) > 0.03)               # off the horizon: the row gives the distance
    if len(usable) < 2:
        return None
    fwd = world[:, 2] / np.where(np.abs(b) > 1e-6, b, 1e-6)
    local = np.column_stack([fwd, a * fwd])                  # (M, 2) each point in the goal camera's frame
    best, best_in = None, np.zeros(M, bool)
    for _ in range(tries):
        i, j = rng.choice(usable, 2, replace=False)
        if fwd[i] <= 0 or fwd[j] <= 0:
            continue
        dw, dl = world[j, :2] - world[i, :2], local[j] - local[i]
        if np.hypot(*dl) < 0.1:
            continue
        yaw = math.atan2(dw[1], dw[0]) - math.atan2(dl[1], dl[0])
        cs, sn = math.cos(yaw), math.sin(yaw)
        xy = world[i, :2] - np.array([cs * local[i, 0] - sn * local[i, 1], sn * local[i, 0] + cs * local[i, 1]])
        pose = np.array([xy[0], xy[1], yaw])
        px, f = project(world, pose, camera, shape)
        inl = (f > 0.1) & (np.linalg.norm(px - goal_px, axis=1) < pixel_error)
        if inl.sum() > best_in.sum():
            best, best_in = pose, inl
    if best is None or best_in.sum() < 3:
        return None

    def residual(p):
        px, _ = project(world[best_in], p, camera, shape)
        return (px - goal_px[best_in]).ravel()

    p = least_squares(residual, best, loss="soft_l1", f_scale=pixel_error).x
    px, f = project(world, p, camera, shape)
    inl = (f > 0.1) & (np.linalg.norm(px - goal_px, axis=1) < pixel_error)
    if inl.sum() < best_in.sum():
        p, inl = best, best_in
    return GoalEstimate(np.array([p[0], p[1], float(wrap_angle(p[2]))]), int(inl.sum()), M)
