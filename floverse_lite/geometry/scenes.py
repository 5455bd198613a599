"""Procedural furnished apartments, deterministic from a seed.

The paper's scenes (HM3D, Gibson) are licensed, so the kit makes its own. An
apartment is built in the order an architect would sketch it:

1. a footprint of 50-150 m^2, a rectangle or an L-shape (two rectangles), and
2. rooms by recursive splitting of the footprint, typed by size (`rooms`);
3. doors on shared walls along a random spanning tree of the room adjacency
   graph, so every room is reachable, and
4. walls with the door openings cut out, lintels and slabs (`walls`);
5. furniture by room type, never overlapping, never in front of a door, and
   never cutting a room off (`furniture`);
6. with `appearance="varied"`, colours, textures and light drawn per
   instance and per apartment from a generator of their own (`appearance`);
   the geometry is that of the flat apartment of the same seed.

This module holds the parameters (`ApartmentConfig`), the draft the steps
fill in (`ApartmentDraft`) and the order of the steps (`generate_apartment`).

Everything is in the world frame: metres, Z up, level 0's floor at z = 0.
`generate_apartment(seed)` returns a `floverse_lite.geometry.sceneio.Scene`;
`save_scene` writes it as a scene folder.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .. import validate
from . import furniture, walls
from .appearance import APPEARANCES, vary
from .rooms import room_area, sample_footprint, split_rooms
from .sceneio import Part, Scene, SceneObject


@dataclass(frozen=True)
class ApartmentConfig:
    """Parameters of the apartment generator (metres, m^2, probabilities)."""

    area: tuple[float, float] = (50.0, 150.0)            # footprint area range, m^2
    l_shape_prob: float = 0.4                            # chance of an L-shaped footprint
    rooms: tuple[int, int] = (4, 9)                      # number of rooms (corridor included)
    m2_per_room: float = 16.0                            # rooms ~ area / this, clipped to `rooms`
    min_room_side: float = 2.0                           # shortest side a room may have, m
    corridor_prob: float = 0.5                           # chance of a corridor when the area allows
    corridor_width: tuple[float, float] = (1.2, 1.5)     # m
    exterior_wall: tuple[float, float] = (0.18, 0.25)    # exterior wall thickness, m
    interior_wall: tuple[float, float] = (0.10, 0.15)    # interior wall thickness, m
    wall_height: tuple[float, float] = (2.5, 2.8)        # floor to ceiling, m
    door_width: tuple[float, float] = (0.8, 1.0)         # door opening width, m
    lintel_height: tuple[float, float] = (2.0, 2.1)      # underside of the lintel above a door, m
    extra_door_prob: float = 0.25                        # chance of a door on a non-tree adjacency
    slab: float = 0.15                                   # floor / ceiling slab thickness, m
    storeys: int = 1                                     # 1 or 2 levels
    door_clear_depth: float = 0.9                        # kept free in front of a door, each side, m
    furniture_gap: float = 0.05                          # least gap between furniture footprints, m
    agent_radius: float = 0.18                           # rooms must stay reachable for this radius, m
    check_resolution: float = 0.05                       # raster of the reachability check, m/px
    appearance: str = "flat"                             # "flat" (one colour per category) or "varied"

    def __post_init__(self):
        for name in ("area", "rooms", "corridor_width", "exterior_wall", "interior_wall", "wall_height",
                     "door_width", "lintel_height"):
            _check_span(name, getattr(self, name), integer=name == "rooms")
        for name in ("l_shape_prob", "corridor_prob", "extra_door_prob"):
            validate.fraction(name, getattr(self, name))
        for name in ("m2_per_room", "min_room_side", "slab", "check_resolution"):
            validate.finite(name, getattr(self, name), above=0.0)
        for name in ("door_clear_depth", "furniture_gap", "agent_radius"):
            validate.finite(name, getattr(self, name), minimum=0.0)
        validate.check_choice("storeys", self.storeys, (1, 2))
        validate.check_choice("appearance", self.appearance, APPEARANCES)
        if self.lintel_height[1] > self.wall_height[0]:
            raise ValueError(f"lintel_height {self.lintel_height} m must stay below wall_height {self.wall_height} m")


def _check_span(name: str, span, integer: bool = False) -> None:
    """A (low, high) range of positive numbers with low <= high, as ApartmentConfig's ranges are."""
    if not isinstance(span, (tuple, list)) or len(span) != 2:
        raise ValueError(f"{name} must be a (low, high) pair, not {span!r}")
    lo, hi = (validate.positive_int(name, v) if integer else validate.finite(name, v, above=0.0) for v in span)
    if lo > hi:
        raise ValueError(f"{name} must be (low, high) with low <= high, not {tuple(span)}")


def generate_apartment(seed: int, config: ApartmentConfig | None = None, name: str | None = None) -> Scene:
    """A furnished apartment, identical for identical (seed, config).

    Returns a Scene in the world frame (metres, Z up) with `levels`, `rooms`,
    `doors`, `walls`, `objects` and one mesh part per wall, lintel, slab and
    piece of furniture (see `floverse_lite.geometry.sceneio` for the fields).
    `config.appearance` "varied" changes only colours, textures and light
    (`floverse_lite.geometry.appearance`).
    """
    seed = validate.seed("seed", seed)
    cfg = config or ApartmentConfig()
    rng = np.random.default_rng(seed)                    # every step draws from it, in this order
    footprint = sample_footprint(rng, cfg)               # 1.
    b = ApartmentDraft.start(cfg, rng)
    z = 0.0
    walls.slab_part(b, footprint, z - cfg.slab, z, "floor", "L0_floor")
    for level in range(cfg.storeys):
        height = float(rng.uniform(*cfg.wall_height))
        b.levels.append(z)
        room_ids = b.add_rooms(split_rooms(footprint, rng, cfg), level)     # 2.
        doors = walls.add_doors(b, room_ids, level)                       # 3.
        walls.add_walls(b, room_ids, doors, level, z, height)             # 4.
        for rid in room_ids:
            furniture.furnish(b, rid, level, z)                           # 5.
        z += height
        kind = "ceiling" if level == cfg.storeys - 1 else "floor"
        walls.slab_part(b, footprint, z, z + cfg.slab, kind, f"L{level}_ceiling")
        z += cfg.slab
    area = sum((r[2] - r[0]) * (r[3] - r[1]) for r in footprint)
    config = asdict(cfg)
    if cfg.appearance == "flat":   # the default leaves no trace: flat scene files stay as they always were
        del config["appearance"]
    meta = {"generator": "floverse_lite.geometry.scenes.generate_apartment", "seed": int(seed),
            "config": config, "footprint": [list(map(float, r)) for r in footprint],
            "area_m2": round(float(area), 3), "shape": "L" if len(footprint) == 2 else "rectangle",
            "exterior_wall": b.t_ext, "interior_wall": b.t_int}
    name = name or f"apartment_{seed:04d}" + ("_2storey" if cfg.storeys == 2 else "")
    scene = Scene(name, b.parts, b.levels, b.rooms, b.doors, b.walls, b.objects, meta)
    if cfg.appearance == "varied":                                        # 6.
        vary(scene, seed)
    return scene


@dataclass
class ApartmentDraft:
    """An apartment being built: the parts and annotations the steps add, and what they share.

    `rect` maps a room id to its rectangle (x0, y0, x1, y1), m; `occ` caches, per level, the
    free-space raster of the furniture step's reachability check.
    """

    cfg: ApartmentConfig
    rng: np.random.Generator
    t_ext: float                                          # exterior wall thickness, m
    t_int: float                                          # interior wall thickness, m
    parts: list[Part] = field(default_factory=list)
    levels: list[float] = field(default_factory=list)
    rooms: list[dict] = field(default_factory=list)
    doors: list[dict] = field(default_factory=list)
    walls: list[dict] = field(default_factory=list)
    objects: list[SceneObject] = field(default_factory=list)
    rect: dict = field(default_factory=dict)
    occ: dict = field(default_factory=dict)

    @staticmethod
    def start(cfg: ApartmentConfig, rng: np.random.Generator) -> "ApartmentDraft":
        """A draft with the apartment's wall thicknesses drawn (exterior first, then interior)."""
        t_ext = float(round(rng.uniform(*cfg.exterior_wall), 3))
        t_int = float(round(rng.uniform(*cfg.interior_wall), 3))
        return ApartmentDraft(cfg, rng, t_ext, t_int)

    def add_rooms(self, cells: list[dict], level: int) -> list[int]:
        """Record the rooms of one level (dicts with `rect` and `type`); returns their ids."""
        ids = []
        for c in cells:
            rid = len(self.rooms)
            x0, y0, x1, y1 = c["rect"]
            self.rooms.append({"id": rid, "type": c["type"], "level": level,
                               "polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
                               "area_m2": round(room_area(c["rect"]), 3)})
            self.rect[rid] = c["rect"]
            ids.append(rid)
        return ids
