"""The furniture catalogue of the procedural apartments.

Every category name comes from the paper's object-category lists (supp. table
"Object categories"). Each entry gives a size range in metres (width along the
wall it stands against, depth into the room, height), where it stands, which
rooms hold it, and a low-poly model as a few boxes. Boxes are written in unit
coordinates of the object's box: x and y in [-0.5, 0.5] (x across the object,
+y its front, the side a person approaches from), z in [0, 1] from the floor.

Colours are one per category, so RGB carries semantics; walls, floor and
ceiling have colours of their own that no category uses. (That is the flat
appearance; varied apartments draw instance colours around these,
`floverse_lite.geometry.appearance`.)
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

# unit boxes (x0, x1, y0, y1, z0, z1) in the object's normalised box
_BLOCK = ((-0.5, 0.5, -0.5, 0.5, 0.0, 1.0),)


def _table(top=0.08, leg=0.07):
    """A top slab of thickness `top` (fraction of the height) on four corner legs."""
    z = 1.0 - top
    out = [(-0.5, 0.5, -0.5, 0.5, z, 1.0)]
    for x0 in (-0.5, 0.5 - leg):
        for y0 in (-0.5, 0.5 - leg):
            out.append((x0, x0 + leg, y0, y0 + leg, 0.0, z))
    return tuple(out)


# a seat at about half the height on two side panels, a backrest along the back (-y) edge
_CHAIR = ((-0.5, 0.5, -0.5, 0.5, 0.45, 0.52),
          (-0.5, 0.5, -0.5, -0.38, 0.52, 1.0),
          (-0.5, -0.38, -0.5, 0.5, 0.0, 0.45),
          (0.38, 0.5, -0.5, 0.5, 0.0, 0.45))
_SOFA = ((-0.5, 0.5, -0.5, 0.5, 0.0, 0.5),      # seat block
         (-0.5, 0.5, -0.5, -0.25, 0.5, 1.0),    # back
         (-0.5, -0.41, -0.25, 0.5, 0.5, 0.72),  # arms
         (0.41, 0.5, -0.25, 0.5, 0.5, 0.72))
_BED = ((-0.5, 0.5, -0.45, 0.5, 0.0, 0.5),      # mattress and frame, height fraction of the headboard
        (-0.5, 0.5, -0.5, -0.45, 0.0, 1.0))     # headboard against the wall
_TOILET = ((-0.3, 0.3, -0.5, -0.2, 0.0, 1.0),   # tank
           (-0.5, 0.5, -0.2, 0.5, 0.0, 0.55))   # bowl
_BATHTUB = ((-0.5, 0.5, -0.5, 0.5, 0.0, 0.2),
            (-0.5, 0.5, -0.5, -0.42, 0.2, 1.0), (-0.5, 0.5, 0.42, 0.5, 0.2, 1.0),
            (-0.5, -0.45, -0.42, 0.42, 0.2, 1.0), (0.45, 0.5, -0.42, 0.42, 0.2, 1.0))
_SHOWER = ((-0.5, 0.5, -0.5, 0.5, 0.0, 0.04),
           (-0.5, 0.5, -0.5, -0.47, 0.04, 1.0), (-0.5, -0.47, -0.47, 0.5, 0.04, 1.0),
           (0.47, 0.5, -0.47, 0.5, 0.04, 1.0), (-0.47, 0.1, 0.47, 0.5, 0.04, 1.0))
_LAMP = ((-0.5, 0.5, -0.5, 0.5, 0.0, 0.04), (-0.08, 0.08, -0.08, 0.08, 0.04, 0.8),
         (-0.5, 0.5, -0.5, 0.5, 0.8, 1.0))
_PLANT = ((-0.3, 0.3, -0.3, 0.3, 0.0, 0.35), (-0.5, 0.5, -0.5, 0.5, 0.35, 1.0))
_TV = ((-0.5, 0.5, -0.1, 0.1, 0.12, 1.0), (-0.15, 0.15, -0.5, 0.5, 0.0, 0.12))
_BOOKCASE = ((-0.5, 0.5, -0.5, 0.5, 0.0, 0.03), (-0.5, 0.5, -0.5, 0.5, 0.97, 1.0),
             (-0.5, -0.46, -0.5, 0.5, 0.03, 0.97), (0.46, 0.5, -0.5, 0.5, 0.03, 0.97),
             (-0.46, 0.46, -0.5, -0.42, 0.03, 0.97),
             (-0.46, 0.46, -0.42, 0.5, 0.32, 0.35), (-0.46, 0.46, -0.42, 0.5, 0.64, 0.67))
_DESK = ((-0.5, 0.5, -0.5, 0.5, 0.93, 1.0), (-0.5, -0.3, -0.5, 0.5, 0.0, 0.93),
         (0.45, 0.5, -0.5, 0.5, 0.0, 0.93))
_STAND = ((-0.5, 0.5, -0.5, 0.5, 0.0, 0.03), (-0.05, 0.05, -0.05, 0.05, 0.03, 1.0),
          (-0.4, 0.4, -0.05, 0.05, 0.85, 0.9))


@dataclass(frozen=True)
class Category:
    """One furniture category: sizes in metres, placement rule, rooms and box model."""

    name: str
    size_min: tuple[float, float, float]   # (width, depth, height), metres
    size_max: tuple[float, float, float]
    placement: str   # "wall", "corner", "center", or relative to an item placed before: "on:X", "front:X", "beside:X", "around:X"
    rooms: tuple[str, ...]
    boxes: tuple = _BLOCK


ROOM_TYPES = ("living room", "kitchen", "dining room", "bedroom", "bathroom", "study", "corridor")

CATALOGUE: dict[str, Category] = {c.name: c for c in [
    # living room
    Category("sofa", (1.8, 0.85, 0.8), (2.4, 1.0, 0.9), "wall", ("living room",), _SOFA),
    Category("coffee_table", (0.9, 0.5, 0.4), (1.2, 0.6, 0.45), "front:sofa", ("living room",), _table()),
    Category("tv_cabinet", (1.4, 0.4, 0.45), (1.8, 0.5, 0.55), "wall", ("living room",)),
    Category("tv", (1.0, 0.2, 0.6), (1.3, 0.25, 0.75), "on:tv_cabinet", ("living room",), _TV),
    Category("easy chair", (0.75, 0.75, 0.85), (0.9, 0.9, 0.95), "corner", ("living room", "bedroom", "study"), _SOFA),
    Category("bookcase", (0.8, 0.3, 1.8), (1.2, 0.4, 2.1), "wall", ("living room", "study", "bedroom"), _BOOKCASE),
    Category("plant", (0.35, 0.35, 0.8), (0.5, 0.5, 1.4), "corner", ("living room", "dining room", "corridor", "study"), _PLANT),
    Category("rug", (1.6, 1.2, 0.01), (2.4, 1.7, 0.02), "center", ("living room", "bedroom")),
    Category("floor-standing_lamp", (0.3, 0.3, 1.5), (0.4, 0.4, 1.75), "corner", ("living room", "bedroom", "study"), _LAMP),
    Category("piano", (1.4, 0.55, 1.1), (1.55, 0.65, 1.3), "wall", ("living room",)),
    Category("side_table", (0.4, 0.4, 0.5), (0.55, 0.55, 0.6), "corner", ("living room", "bedroom"), _table()),
    # bedroom
    Category("bed", (1.4, 1.95, 1.0), (1.8, 2.1, 1.1), "wall", ("bedroom",), _BED),
    Category("nightstand", (0.4, 0.35, 0.5), (0.55, 0.45, 0.6), "beside:bed", ("bedroom",)),
    Category("wardrobe", (1.0, 0.55, 1.9), (2.0, 0.65, 2.2), "wall", ("bedroom", "corridor")),
    Category("dresser", (1.0, 0.45, 0.8), (1.4, 0.5, 0.9), "wall", ("bedroom",)),
    Category("dressing_table", (0.9, 0.42, 0.74), (1.2, 0.5, 0.78), "wall", ("bedroom",), _DESK),
    # bathroom
    Category("toilet", (0.38, 0.65, 0.75), (0.42, 0.72, 0.8), "wall", ("bathroom",), _TOILET),
    Category("bathtub", (1.5, 0.7, 0.55), (1.7, 0.8, 0.6), "wall", ("bathroom",), _BATHTUB),
    Category("washbasin", (0.5, 0.42, 0.82), (0.7, 0.5, 0.88), "wall", ("bathroom",)),
    Category("shower", (0.8, 0.8, 2.0), (0.9, 0.9, 2.05), "corner", ("bathroom",), _SHOWER),
    Category("washing machine", (0.6, 0.58, 0.84), (0.6, 0.62, 0.86), "wall", ("bathroom", "kitchen")),
    Category("bathroom_cabinet", (0.5, 0.3, 1.5), (0.7, 0.35, 1.8), "wall", ("bathroom",)),
    # kitchen
    Category("refrigerator", (0.6, 0.65, 1.7), (0.75, 0.75, 1.9), "wall", ("kitchen",)),
    Category("stove", (0.6, 0.6, 0.9), (0.6, 0.6, 0.92), "wall", ("kitchen",)),
    Category("kitchen lower cabinet", (1.2, 0.6, 0.88), (2.4, 0.62, 0.92), "wall", ("kitchen",)),
    Category("sink", (0.8, 0.6, 0.88), (1.0, 0.62, 0.92), "wall", ("kitchen",)),
    Category("dishwasher", (0.6, 0.6, 0.85), (0.6, 0.62, 0.87), "wall", ("kitchen",)),
    Category("microwave", (0.45, 0.35, 0.28), (0.55, 0.4, 0.32), "on:kitchen lower cabinet", ("kitchen",)),
    Category("kitchen table", (0.8, 0.7, 0.74), (1.2, 0.8, 0.77), "center", ("kitchen",), _table()),
    # dining room
    Category("dining_table", (1.4, 0.8, 0.74), (1.8, 1.0, 0.77), "center", ("dining room", "living room"), _table()),
    Category("dining_chair", (0.42, 0.45, 0.85), (0.48, 0.5, 0.95), "around:dining_table", ("dining room", "living room", "kitchen"), _CHAIR),
    Category("sideboard", (1.4, 0.42, 0.8), (1.8, 0.5, 0.9), "wall", ("dining room",)),
    Category("display cabinet", (0.8, 0.38, 1.7), (1.1, 0.45, 1.9), "wall", ("dining room", "living room")),
    # study
    Category("desk", (1.1, 0.6, 0.74), (1.6, 0.75, 0.77), "wall", ("study", "bedroom"), _DESK),
    Category("office chair", (0.55, 0.55, 0.95), (0.65, 0.65, 1.1), "front:desk", ("study", "bedroom"), _CHAIR),
    Category("shelving", (0.8, 0.35, 1.6), (1.1, 0.4, 1.9), "wall", ("study",), _BOOKCASE),
    # corridor
    Category("shoe_cabinet", (0.8, 0.3, 0.9), (1.0, 0.35, 1.1), "wall", ("corridor",)),
    Category("bench", (0.9, 0.35, 0.42), (1.2, 0.42, 0.46), "wall", ("corridor",)),
    Category("clothing stand", (0.5, 0.4, 1.6), (0.6, 0.45, 1.8), "corner", ("corridor", "bedroom"), _STAND),
]}

# What a room of each type holds: (category, probability, how many at most), placed in this order.
ROOM_CONTENTS: dict[str, tuple[tuple[str, float, int], ...]] = {
    "living room": (("sofa", 1.0, 1), ("coffee_table", 0.9, 1), ("tv_cabinet", 0.9, 1), ("tv", 1.0, 1),
                    ("easy chair", 0.6, 2), ("bookcase", 0.6, 2), ("display cabinet", 0.3, 1), ("piano", 0.2, 1),
                    ("dining_table", 0.3, 1), ("dining_chair", 1.0, 4), ("rug", 0.5, 1),
                    ("floor-standing_lamp", 0.6, 1), ("side_table", 0.5, 1), ("plant", 0.7, 2)),
    "kitchen": (("refrigerator", 1.0, 1), ("stove", 1.0, 1), ("kitchen lower cabinet", 1.0, 2), ("sink", 1.0, 1),
                ("dishwasher", 0.5, 1), ("microwave", 0.7, 1), ("washing machine", 0.3, 1),
                ("kitchen table", 0.5, 1), ("dining_chair", 1.0, 2)),
    "dining room": (("dining_table", 1.0, 1), ("dining_chair", 1.0, 6), ("sideboard", 0.8, 1),
                    ("display cabinet", 0.5, 1), ("plant", 0.6, 2)),
    "bedroom": (("bed", 1.0, 1), ("nightstand", 0.9, 2), ("wardrobe", 0.9, 1), ("dresser", 0.4, 1),
                ("dressing_table", 0.3, 1), ("desk", 0.3, 1), ("office chair", 1.0, 1), ("bookcase", 0.2, 1),
                ("easy chair", 0.2, 1), ("floor-standing_lamp", 0.3, 1), ("clothing stand", 0.2, 1),
                ("side_table", 0.2, 1), ("rug", 0.3, 1)),
    "bathroom": (("toilet", 1.0, 1), ("washbasin", 1.0, 1), ("bathtub", 0.5, 1), ("shower", 0.6, 1),
                 ("washing machine", 0.3, 1), ("bathroom_cabinet", 0.5, 1)),
    "study": (("desk", 1.0, 1), ("office chair", 1.0, 1), ("bookcase", 0.9, 2), ("shelving", 0.5, 1),
              ("easy chair", 0.3, 1), ("floor-standing_lamp", 0.5, 1), ("plant", 0.4, 1)),
    "corridor": (("shoe_cabinet", 0.7, 1), ("bench", 0.3, 1), ("clothing stand", 0.4, 1), ("wardrobe", 0.2, 1),
                 ("plant", 0.4, 1)),
}

WALL_COLOR = np.array([228, 222, 208, 255], np.uint8)
FLOOR_COLOR = np.array([122, 100, 82, 255], np.uint8)
CEILING_COLOR = np.array([250, 250, 250, 255], np.uint8)
ROOM_COLORS = {"living room": "#f4d58d", "kitchen": "#9ad1d4", "dining room": "#f2a65a", "bedroom": "#b8b8f3",
               "bathroom": "#7fc8a9", "study": "#e5989b", "corridor": "#d9d9d9"}


def category_color(name: str) -> np.ndarray:
    """(4,) uint8 RGBA colour of a category: hues spread by the golden ratio, saturated, never grey."""
    i = sorted(CATALOGUE).index(name)
    h = (0.13 + i * 0.61803398875) % 1.0
    s = 0.55 + 0.35 * ((i * 7) % 5) / 4
    v = 0.55 + 0.4 * ((i * 3) % 4) / 3
    r, g, b = colorsys.hsv_to_rgb(h, s, v)
    return np.array([round(r * 255), round(g * 255), round(b * 255), 255], np.uint8)

# The paper evaluates object goals on categories seen in training and on categories that occur only in its
# validation list (supp. table "Object categories"). All of the kit's categories are in the paper's training
# list, so the kit holds out a fixed few of its own instead: they never appear as object goals in the train
# split, and eval-split episodes record whether their category was seen.
UNSEEN_CATEGORIES = ("piano", "display cabinet", "shoe_cabinet", "dressing_table", "clothing stand", "side_table")
