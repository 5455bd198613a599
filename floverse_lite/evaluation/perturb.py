"""Robustness: the floor plan the agent is given, made wrong on purpose (paper §6, the kit's sweeps).

A real floor plan is never exactly registered with the building. The sweeps
give the agent a plan that is
- shifted: the walls drawn `shift` metres further along world +x than they are;
- rotated: turned by `rotate` radians (counter-clockwise) about the plan's centre;
- scaled: stretched by `scale` about the plan's centre;
- the `paper` preset: Algorithm A1 with the paper's pixel numbers, whose 15
  dilations close every door (`FloorPlanConfig.paper()`; `bench floorplan`).
The raster keeps its frame (resolution, origin, shape): only its content
moves, so an agent reads it exactly as it reads a true plan. Wall pixels are
resampled with nearest neighbour; what moves in from outside the raster is
free (255). Pose noise, the other sweep, is in `ProtocolConfig`.
"""
from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.ndimage import map_coordinates

from ..geometry.floorplan import FloorPlan, FloorPlanConfig
from ..geometry.floorplan import floor_plan as build_floor_plan

if TYPE_CHECKING:
    from ..data.episodes import LevelMaps


def plan_moved(shift: float, rotate: float, scale: float) -> bool:
    """Whether these settings move the plan against the scene (anything but 0 m, 0 rad, scale 1)."""
    return not (shift == 0 and rotate == 0 and scale == 1)


def transform_plan(floor_plan: FloorPlan, shift: float = 0.0, rotate: float = 0.0, scale: float = 1.0) -> FloorPlan:
    """A copy of `floor_plan` whose walls are moved by x -> c + scale * R(rotate) (x - c) + (shift, 0), world metres.

    c is the centre of the plan's raster. With the defaults the plan is returned unchanged (a copy).
    """
    if scale <= 0:
        raise ValueError(f"plan scale must be > 0, got {scale}")
    if not plan_moved(shift, rotate, scale):
        return replace(floor_plan, image=floor_plan.image.copy())
    H, W = floor_plan.image.shape
    rc = np.stack(np.mgrid[0:H, 0:W], axis=-1).reshape(-1, 2) + 0.5             # (H*W, 2) pixel centres
    p = floor_plan.frame.pixel_to_world(rc)                                      # (H*W, 2) world
    c = floor_plan.frame.pixel_to_world(np.array([H / 2, W / 2]))
    q = p - c - np.array([shift, 0.0])                                           # undo the shift, then
    cs, sn = np.cos(-rotate), np.sin(-rotate)                                    # the rotation and the scale
    src = c + (q @ np.array([[cs, sn], [-sn, cs]])) / scale                      # (H*W, 2) world source points
    src_rc = floor_plan.frame.world_to_pixel(src) - 0.5                          # continuous, centre-based
    img = map_coordinates(floor_plan.image, src_rc.T, order=0, mode="constant", cval=255).reshape(H, W)
    return replace(floor_plan, image=img.astype(np.uint8))


def agent_plan(scene, maps: LevelMaps, eval_config) -> FloorPlan:
    """The floor plan the agent gets under `eval_config` (a `runner.EvalConfig`): the level's
    (`maps.floor_plan`) or the paper preset's (`eval_config.plan`), then shifted, rotated and scaled by
    its `plan_*` settings."""
    plan = maps.floor_plan
    if eval_config.plan == "paper":
        plan = build_floor_plan(scene, maps.level, FloorPlanConfig.paper(maps.floor_plan.resolution))
    return transform_plan(plan, eval_config.plan_shift, eval_config.plan_rotate, eval_config.plan_scale)


def agent_rooms(maps: LevelMaps, eval_config):
    """The typed rooms the agent gets with its plan (`geometry.typedrooms.TypedRooms`, for `plan_rooms`): the
    level's, or None when the level has none or `eval_config` moves, turns or scales the plan (its rooms would
    no longer lie on its walls)."""
    moved = plan_moved(eval_config.plan_shift, eval_config.plan_rotate, eval_config.plan_scale)
    return None if moved else maps.rooms
