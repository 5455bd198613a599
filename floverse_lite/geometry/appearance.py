"""How a procedural apartment looks: "flat" (one colour per category) or "varied".

Flat scenes give every object of a category the same colour and every
apartment the same walls, floor and light: clear teaching pictures, but an
agent can then find an object goal by colour lookup. Varied scenes
(`ApartmentConfig(appearance="varied")`) draw, from the apartment's seed:

- per instance, a colour in a band around its category's colour: hue within
  +-`HUE_BAND`, saturation and brightness scaled by `SAT_BAND` / `VAL_BAND`;
- per instance, a procedural texture of its category's material (wood grain,
  fabric, smooth, leaves; `floverse_lite.geometry.textures`), one of a few
  variants drawn per apartment, at its own scale;
- per apartment, wall and ceiling colours on plaster, and a floor of wooden
  planks or tiles;
- per apartment, the light: direction, ambient and diffuse strength, and a
  slightly warm or cool colour (`Scene.meta["lighting"]`, which the simulator
  uses).

Only `Part.color`, `Part.texture`, `Part.texture_scale` and
`Scene.meta["appearance"]` / `["lighting"]` change: vertices, faces, part
order, object ids, rooms and everything else geometric are exactly those of
the flat scene of the same seed. The draws come from a generator of their
own (`appearance_rng`), never from the geometry's, so the geometry's random
stream is untouched, and the same seed gives the same appearance.
"""
from __future__ import annotations

import colorsys

import numpy as np

from . import textures
from .catalogue import category_color
from .sceneio import Scene

APPEARANCES = ("flat", "varied")
APPEARANCE_STREAM = 0x61707065     # ("appe") second word of the appearance generator's seed
HUE_BAND = 0.045                   # instance hue = category hue +- this (hue in [0, 1))
SAT_BAND = (0.65, 1.15)            # instance saturation = category saturation x U(band)
VAL_BAND = (0.70, 1.20)            # instance brightness = category brightness x U(band)
VARIANTS = 3                       # textures drawn per material and apartment

# The material of each catalogue category (anything else: "smooth").
CATEGORY_MATERIAL: dict[str, str] = {
    **{c: "wood" for c in (
        "coffee_table", "tv_cabinet", "bookcase", "side_table", "nightstand", "wardrobe", "dresser",
        "dressing_table", "kitchen lower cabinet", "kitchen table", "dining_table", "dining_chair", "sideboard",
        "display cabinet", "desk", "shelving", "shoe_cabinet", "bench", "clothing stand")},
    **{c: "fabric" for c in ("sofa", "easy chair", "rug", "bed", "office chair")},
    "plant": "leaves",
}
# metres of surface one texture image covers, per material: U(lo, hi) per part
TEXTURE_SCALE: dict[str, tuple[float, float]] = {
    "wood": (0.4, 0.8), "planks": (0.8, 1.6), "fabric": (0.15, 0.35), "tiles": (0.6, 1.2),
    "plaster": (1.0, 2.0), "smooth": (0.5, 1.0), "leaves": (0.2, 0.4)}


def appearance_rng(seed: int) -> np.random.Generator:
    """The appearance's own generator for an apartment seed (independent of the geometry's)."""
    return np.random.default_rng([int(seed), APPEARANCE_STREAM])


def vary(scene: Scene, seed: int) -> None:
    """Give a generated apartment the varied look drawn from `seed`, in place (see the module docstring).

    Parts of kind "object" must have `object_id` into `scene.objects`; structure
    parts are recognised by kind (wall, lintel, floor, ceiling); others are left as they are.
    """
    rng = appearance_rng(seed)
    lighting = draw_lighting(rng)
    library = {m: [textures.make(m, rng) for _ in range(VARIANTS)] for m in textures.MATERIALS}
    wall_rgb = _hsv(rng.uniform(0, 1), rng.uniform(0.03, 0.18), rng.uniform(0.78, 0.95))
    ceiling_rgb = _hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.05), rng.uniform(0.9, 1.0))
    floor_mat = "planks" if rng.random() < 0.6 else "tiles"
    if floor_mat == "planks":
        floor_rgb = _hsv(rng.uniform(0.04, 0.11), rng.uniform(0.35, 0.65), rng.uniform(0.4, 0.8))
    else:
        floor_rgb = _hsv(rng.uniform(0, 1), rng.uniform(0.0, 0.25), rng.uniform(0.55, 0.9))
    looks = {"wall": (wall_rgb, "plaster"), "lintel": (wall_rgb, "plaster"),
             "ceiling": (ceiling_rgb, "plaster"), "floor": (floor_rgb, floor_mat)}
    scales = {kind: _scale(rng, mat) for kind, (_, mat) in looks.items()}   # one scale per surface kind
    for part in scene.parts:
        if part.kind in looks:
            rgb, mat = looks[part.kind]
            part.color = rgb.copy()
            part.texture, part.texture_scale = library[mat][0], scales[part.kind]
        elif part.kind == "object" and 0 <= part.object_id < len(scene.objects):
            category = scene.objects[part.object_id].category
            mat = CATEGORY_MATERIAL.get(category, "smooth")
            part.color = instance_color(category, rng)
            part.texture = library[mat][int(rng.integers(VARIANTS))]
            part.texture_scale = _scale(rng, mat)
    scene.meta["appearance"] = "varied"
    scene.meta["lighting"] = lighting


def instance_color(category: str, rng: np.random.Generator) -> np.ndarray:
    """(4,) uint8 RGBA: a colour in the band around the category's flat colour."""
    r, g, b = category_color(category)[:3] / 255.0
    h, s, v = colorsys.rgb_to_hsv(r, g, b)
    h = (h + rng.uniform(-HUE_BAND, HUE_BAND)) % 1.0
    s = float(np.clip(s * rng.uniform(*SAT_BAND), 0.15, 1.0))
    v = float(np.clip(v * rng.uniform(*VAL_BAND), 0.25, 1.0))
    return _hsv(h, s, v)


def draw_lighting(rng: np.random.Generator) -> dict:
    """A scene's light: `direction` (3,) towards the light, world frame (unit, from 30-77 degrees above
    the horizon), `ambient` and `diffuse` coefficients, and RGB `color` (white, a little warm or cool)."""
    az, el = rng.uniform(0, 2 * np.pi), rng.uniform(0.52, 1.35)
    warm = rng.uniform(-0.06, 0.10)
    return {"direction": [round(float(x), 4) for x in (np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                                                        np.sin(el))],
            "ambient": round(float(rng.uniform(0.45, 0.70)), 4),
            "diffuse": round(float(rng.uniform(0.30, 0.50)), 4),
            "color": [round(1.0 - max(-warm, 0.0), 4), round(1.0 - abs(warm) / 2, 4),
                      round(1.0 - max(warm, 0.0), 4)]}


def _scale(rng: np.random.Generator, material: str) -> float:
    return round(float(rng.uniform(*TEXTURE_SCALE[material])), 4)


def _hsv(h: float, s: float, v: float) -> np.ndarray:
    r, g, b = colorsys.hsv_to_rgb(h, s, v)
    return np.array([round(r * 255), round(g * 255), round(b * 255), 255], np.uint8)
