"""Pictures of scenes, plans and trajectories (matplotlib, headless-safe).

Every function draws into a given `ax` (or makes one) and returns it, so the
notebooks and the command line compose them freely. World-frame drawings use
metres on both axes with x to the right and y up (north up), the same
orientation as floor-plan images.
"""
from __future__ import annotations

import numpy as np

from .geometry.catalogue import ROOM_COLORS, category_color
from .result_plots import _axes




def plot_scene_topdown(scene, level: int = 0, ax=None, labels: bool = True, doors: bool = True):
    """Rooms coloured by type, walls in black, objects as coloured boxes with their category names."""
    from matplotlib.patches import Patch, Polygon

    ax = _axes(ax)
    seen = {}
    for room in scene.rooms:
        if room["level"] != level:
            continue
        color = ROOM_COLORS.get(room["type"], "#eeeeee")
        ax.add_patch(Polygon(room["polygon"], closed=True, facecolor=color, edgecolor="none"))
        seen[room["type"]] = color
        c = np.mean(room["polygon"], axis=0)
        if labels:
            ax.text(c[0], c[1], room["type"], ha="center", va="center", fontsize=8, style="italic",
                    color="#555555")
    for wall in scene.walls:
        if wall["level"] == level:
            ax.add_patch(Polygon(wall["polygon"], closed=True, facecolor="black", edgecolor="none"))
    if doors:
        for d in scene.doors:
            if d["level"] == level:
                ax.plot(*d["center"], marker="|" if d["axis"] == "x" else "_", color="#c0392b", ms=9, mew=2)
    for obj in scene.objects_on_level(level):
        rgb = category_color(obj.category)[:3] / 255 if _in_catalogue(obj.category) else (0.5, 0.5, 0.5)
        ax.add_patch(Polygon(obj.footprint(), closed=True, facecolor=rgb, edgecolor="k", lw=0.4,
                             alpha=0.5 if obj.size[2] < 0.05 else 0.9))
        if labels and obj.size[2] >= 0.05:
            ax.text(obj.center[0], obj.center[1], obj.category.replace("_", " "), ha="center", va="center",
                    fontsize=5.5)
    if not scene.rooms:  # a bare mesh: show its extent at least
        b = scene.bounds()
        ax.set_xlim(b[0, 0], b[1, 0])
        ax.set_ylim(b[0, 1], b[1, 1])
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if seen:
        ax.legend(handles=[Patch(color=c, label=t) for t, c in seen.items()], fontsize=7,
                  loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return ax


def render_scene_3d(scene, ax=None, level: int | None = 0, elev: float = 55, azim: float = -60,
                    hide=("ceiling",), max_faces: int = 60000):
    """A 3-D view of the mesh (ceiling removed so that rooms are visible), one colour per part.

    level: draw only parts whose lowest point is on this level (None: all).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax = _axes(ax, figsize=(8, 6), projection="3d")
    tris, cols = [], []
    levels = list(scene.levels) + [np.inf]
    for p in scene.parts:
        if p.kind in hide:
            continue
        if level is not None and scene.levels:
            z = p.vertices[:, 2].min() + 1e-3
            lo, hi = levels[level] - 0.5, levels[level + 1] if level + 1 < len(levels) else np.inf
            if not (lo <= z < hi):
                continue
        tris.append(p.vertices[p.faces])
        cols.append(np.repeat(p.color[None, :3] / 255, len(p.faces), axis=0))
    tris, cols = np.concatenate(tris), np.concatenate(cols)
    if len(tris) > max_faces:  # a huge real mesh: draw its largest faces only, for speed
        area = np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
        keep = np.sort(np.argsort(-area, kind="stable")[:max_faces])
        tris, cols = tris[keep], cols[keep]
    # simple Lambert shading from a fixed light so that box faces read as 3-D
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    shade = 0.55 + 0.45 * np.abs(n @ light)
    ax.add_collection3d(Poly3DCollection(tris, facecolors=np.clip(cols * shade[:, None], 0, 1),
                                         edgecolors="none"))
    lo, hi = tris.reshape(-1, 3).min(0), tris.reshape(-1, 3).max(0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect((hi - lo) + 1e-6)
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    return ax


def _in_catalogue(name: str) -> bool:
    from .geometry.catalogue import CATALOGUE

    return name in CATALOGUE


def screen_raster(image: np.ndarray, frame, max_pixels: int, reduce: str = "min"):
    """A top-down raster cut down to at most `max_pixels` on its longer side, for drawing.

    image: (H, W) raster on `frame` (a GridFrame: row 0 north, column 0 west). Blocks of k x k
    pixels (k the smallest integer that fits) become one pixel by `reduce` ("min": a wall pixel,
    0, anywhere in the block shows; "mean": the share of the block, e.g. of free pixels).
    Returns (reduced (ceil(H/k), ceil(W/k)) array, its imshow extent (x_min, x_max, y_min, y_max) m).
    A raster that fits is returned as it is. Drawing a 2-megapixel plan costs matplotlib seconds;
    a figure shows about a thousand pixels across anyway.
    """
    h, w = image.shape[:2]
    k = max(1, -(-max(h, w) // max_pixels))
    x0, _, _, y1 = frame.extent
    if k == 1:
        return image, frame.extent
    hp, wp = -(-h // k) * k, -(-w // k) * k
    pad = 255 if reduce == "min" else 0            # outside the raster: no wall, not free
    a = np.full((hp, wp), pad, image.dtype if reduce == "min" else np.float32)
    a[:h, :w] = image
    blocks = a.reshape(hp // k, k, wp // k, k)
    out = blocks.min(axis=(1, 3)) if reduce == "min" else blocks.mean(axis=(1, 3))
    res = frame.resolution
    return out, (x0, x0 + wp * res, y1 - hp * res, y1)


def plot_overview(floor_plan, navmap=None, goals=None, ax=None, viewpoints: bool = True, max_pixels: int = 1000):
    """Floor plan (walls black), navigable space (green) and object goals (boxes, viewpoint dots), world metres.

    floor_plan: a FloorPlan; navmap: a NavMap (any frame); goals: an ObjectGoalSet.
    max_pixels: rasters are drawn cut down to this many pixels on their longer side
    (`screen_raster`: walls kept by a block minimum, free space shaded by its share of a block).
    """
    from matplotlib.patches import Polygon

    ax = _axes(ax)
    img, extent = screen_raster(floor_plan.image, floor_plan.frame, max_pixels, "min")
    ax.imshow(img, cmap="gray", vmin=0, vmax=255, extent=extent, zorder=0, interpolation="nearest")
    if navmap is not None:
        share, extent = screen_raster(navmap.free.astype(np.float32), navmap.frame, max_pixels, "mean")
        rgba = np.zeros(share.shape + (4,), np.float32)
        rgba[..., :3] = (0.2, 0.7, 0.3)
        rgba[..., 3] = 0.45 * share
        ax.imshow(rgba, extent=extent, zorder=1, interpolation="nearest")
    if goals is not None:
        for g in goals.goals:
            ax.add_patch(Polygon(g.object.footprint(), closed=True, fill=False, edgecolor="#1f5fbf", lw=0.8,
                                 zorder=2))
            if viewpoints and len(g.viewpoints):
                ax.plot(g.viewpoints[:, 0], g.viewpoints[:, 1], ".", ms=2, color="#e67e22", zorder=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def plot_trajectory(poses, ax=None, color="tab:red", label=None, arrows_every: int = 10, marks=None,
                    lw: float = 1.5):
    """An expert or agent trajectory on a world-frame plot (metres): line, start (o), end (*), headings.

    poses: (N, 3) world [x, y, yaw] or (N, 2) world [x, y]. arrows_every: a heading arrow every
    this many poses (0: none; needs yaw). marks: pose indices to label with their number
    (e.g. where an RGB-D strip shows frames). Draw a plan first (`plot_overview`) to see it on the floor.
    """
    p = np.asarray(poses, float)
    ax = _axes(ax)
    ax.plot(p[:, 0], p[:, 1], "-", color=color, lw=lw, label=label, zorder=4)
    ax.plot(*p[0, :2], "o", color=color, mec="k", ms=7, zorder=5)
    ax.plot(*p[-1, :2], "*", color=color, mec="k", ms=12, zorder=5)
    if arrows_every and p.shape[1] >= 3:
        a = p[::arrows_every]
        ax.quiver(a[:, 0], a[:, 1], np.cos(a[:, 2]), np.sin(a[:, 2]), color=color, scale=30, width=0.004,
                  zorder=5)
    for i in marks if marks is not None else ():
        ax.annotate(str(int(i)), p[int(i), :2], xytext=(4, 4), textcoords="offset points", fontsize=8,
                    color="k", bbox=dict(boxstyle="round,pad=0.15", fc="white", ec=color, lw=0.8), zorder=6)
        ax.plot(*p[int(i), :2], "s", color=color, mec="k", ms=5, zorder=6)
    ax.set_aspect("equal")
    return ax


def plot_rgbd_strip(rgb, depth, indices, axes=None, max_depth: float = 5.0):
    """RGB frames (top row) and depth frames (bottom row) at the chosen waypoints of one episode.

    rgb: (N, H, W, 3) uint8; depth: (N, H, W) metres (divide a dataset's uint16 millimetres by 1000);
    indices: the waypoint numbers to show; axes: a (2, len(indices)) array of axes, or None to make
    them. Depth is drawn from 0 (dark) to `max_depth` metres (bright). Returns the axes.
    """
    import matplotlib.pyplot as plt

    idx = [int(i) for i in indices]
    if axes is None:
        _, axes = plt.subplots(2, len(idx), figsize=(1.8 * len(idx), 3.8), squeeze=False)
    for j, i in enumerate(idx):
        axes[0, j].imshow(rgb[i])
        axes[1, j].imshow(depth[i], cmap="viridis", vmin=0.0, vmax=max_depth)
        axes[0, j].set_title(f"waypoint {i}", fontsize=8)
        for a in axes[:, j]:
            a.set_xticks([])
            a.set_yticks([])
    axes[0, 0].set_ylabel("RGB")
    axes[1, 0].set_ylabel(f"depth 0-{max_depth:g} m")
    return axes


def plot_local_map(image, grid, ax=None, cmap="gray", vmin=None, vmax=None, trajectories=(), colors=None,
                   labels=None, title=None, colorbar: bool = False):
    """A BEV map of the refiner (occupancy, SDF, a loss landscape) in the agent frame, with trajectories.

    image: (rows, cols) on `grid` (a `floverse_lite.models.bev.BEVGrid`; row 0 nearest the agent,
    column 0 the leftmost). Drawn forward up and the agent's left on the left: the horizontal axis
    is -y, the vertical x, metres (`grid.extent`, `grid.plot_xy`). trajectories: (T, 2) agent-frame
    positions each, drawn from the agent (a triangle at the origin). Returns the axes.
    """
    ax = _axes(ax, figsize=(6, 3))
    im = ax.imshow(np.asarray(image), origin="lower", extent=grid.extent, cmap=cmap, vmin=vmin, vmax=vmax,
                   interpolation="nearest")
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.025, pad=0.02)
    for k, tr in enumerate(trajectories):
        tr = np.concatenate([np.zeros((1, 2)), np.asarray(tr, float)])
        u, v = grid.plot_xy(tr)
        ax.plot(u, v, ".-", color=(colors[k] if colors else None), lw=1.5, ms=4,
                label=(labels[k] if labels else None))
    ax.plot([0], [grid.x0], "^", color="tab:blue", mec="k", ms=9, zorder=5)
    ax.set_xlabel("right (-y), m")
    ax.set_ylabel("forward (x), m")
    ax.set_xlim(grid.extent[0], grid.extent[1])
    ax.set_ylim(grid.extent[2], grid.extent[3])
    ax.set_aspect("equal")
    if title:
        ax.set_title(title, fontsize=9)
    if labels:
        ax.legend(fontsize=7, loc="upper right")

def plot_refined_plans(depth, picture, grid, coarse, refined, expert=None, axes=None, legend: bool = False,
                       title: str | None = None, half_width: float = 1.5, max_depth: float = 5.0):
    """One frame of the refiner at work: its depth image above, its local map below with the planner's coarse
    plans (red), the refiner's plans from them (green) and the expert (blue).

    depth (H, W) m; picture (rows, cols) on `grid` (`evaluation.refinement.local_map_picture`); coarse,
    refined (n, T, 2) and expert (T, 2) agent-frame positions, m. axes: two axes (depth, map), made when None;
    the map is cut to +-half_width m sideways. Returns (depth axes, map axes, the depth AxesImage, for a colorbar).
    """
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(2, 1, figsize=(3.4, 4.6), gridspec_kw={"height_ratios": [1, 1.1]})
    ax_d, ax_m = axes
    im = ax_d.imshow(np.asarray(depth), cmap="viridis", vmin=0, vmax=max_depth)
    ax_d.set_xticks([]); ax_d.set_yticks([])
    if title:
        ax_d.set_title(title, fontsize=8)
    n = len(coarse)
    trajs = [*coarse, *refined] + ([expert] if expert is not None else [])
    colors = ["tab:red"] * n + ["tab:green"] * len(refined) + ["tab:blue"] * (expert is not None)
    labels = None
    if legend:
        labels = ["coarse"] + [None] * (n - 1) + ["refined"] + [None] * (len(refined) - 1) + ["expert"] * (expert is not None)
    plot_local_map(picture, grid, ax=ax_m, vmin=0, vmax=1, trajectories=trajs, colors=colors, labels=labels)
    ax_m.set_xlim(-half_width, half_width)
    return ax_d, ax_m, im

def plot_episode(record: dict, floor_plan=None, ax=None, trace=None, color="tab:red"):
    """An evaluated episode on its floor plan: executed positions, start, goal (1 m circle), and, with a
    trace (`evaluation.protocol.run_episode(..., trace=[])`), the trajectory chosen at each inference."""
    import matplotlib.pyplot as plt

    ax = _axes(ax)
    if floor_plan is not None:
        ax.imshow(floor_plan.image, cmap="gray", extent=floor_plan.frame.extent, vmin=0, vmax=255)
    pos = np.asarray(record["positions"], float)
    for t in trace or ():
        ax.plot(t["trajectory"][:, 0], t["trajectory"][:, 1], "-", color="tab:blue", lw=0.8, alpha=0.6, zorder=3)
    plot_trajectory(pos, ax=ax, color=color, arrows_every=0)
    g = record["goal"]
    ax.add_patch(plt.Circle(g, 1.0, fill=False, ec="tab:green", lw=1.5, zorder=4))
    ax.plot(*g, "X", color="tab:green", mec="k", ms=9, zorder=5)
    verdict = "success" if record["success"] else f"failure: {record['failure']}"
    ax.set_title(f"{record['goal_type']}: {verdict}, SPL {record['spl']:.2f}, {record['collisions']} collisions, "
                 f"{record['steps']} steps", fontsize=9)
    pad = 1.5
    ax.set_xlim(min(pos[:, 0].min(), g[0]) - pad, max(pos[:, 0].max(), g[0]) + pad)
    ax.set_ylim(min(pos[:, 1].min(), g[1]) - pad, max(pos[:, 1].max(), g[1]) + pad)
    ax.set_aspect("equal")
    return ax


def save_episode_strip(png, record: dict, trace: list, floor_plan=None, frames: int = 6):
    """Write a PNG: the episode on its plan (left) and RGB / depth at `frames` inferences spread over it."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .fileio import atomic_write

    idx = np.unique(np.linspace(0, len(trace) - 1, min(frames, len(trace))).round().astype(int))
    fig = plt.figure(figsize=(4.5 + 1.6 * len(idx), 4.2))
    gs = fig.add_gridspec(2, len(idx) + 3)
    plot_episode(record, floor_plan, ax=fig.add_subplot(gs[:, :3]), trace=trace)
    for j, i in enumerate(idx):
        for row, key in enumerate(("rgb", "depth")):
            a = fig.add_subplot(gs[row, 3 + j])
            a.imshow(trace[i][key], **({} if key == "rgb" else {"cmap": "viridis", "vmin": 0, "vmax": 5}))
            a.set_xticks([])
            a.set_yticks([])
            if row == 0:
                a.set_title(f"step {trace[i]['step']}", fontsize=8)
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return atomic_write(png, buf.getvalue())


def _white_number(ax, x, y, text, fontsize=6.5, zorder=6):
    """A label that reads on any fill: white text with a black outline."""
    import matplotlib.patheffects as pe

    ax.text(x, y, text, ha="center", va="center", fontsize=fontsize, color="white", zorder=zorder,
            fontweight="bold", path_effects=[pe.withStroke(linewidth=1.6, foreground="black")])


def _room_label_spot(polygon, boxes, cell: float = 0.05) -> tuple[float, float]:
    """The point of a room (polygon (N, 2) m) farthest from its walls and from the object footprints
    `boxes` (each (4, 2) m): where a room's name covers nothing. World (x, y) metres."""
    from matplotlib.path import Path
    from scipy.ndimage import distance_transform_edt

    poly = np.asarray(polygon, float)
    lo, hi = poly.min(0), poly.max(0)
    xs, ys = np.arange(lo[0], hi[0], cell) + cell / 2, np.arange(lo[1], hi[1], cell) + cell / 2
    gx, gy = np.meshgrid(xs, ys)                                    # (ny, nx) cell centres
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    inside = Path(poly).contains_points(pts)
    for b in boxes:
        inside &= ~Path(b).contains_points(pts, radius=-0.15)       # 0.15 m clear of each box
    mask = inside.reshape(gx.shape)
    if not mask.any():
        return tuple(poly.mean(0))
    k = int(np.argmax(distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1]))
    return float(pts[k, 0]), float(pts[k, 1])


def plot_scene_keyed(scene, level: int = 0, ax=None, doors: bool = True, legend_fontsize: float = 7):
    """Rooms coloured by type, walls black, doors red, and every object a box in its category's colour
    carrying its category's number, with the numbers' key beside the axes.

    A number fits on the smallest box, so the labels never cover one another however crowded a room is;
    each room's name sits at the spot of the room farthest from its walls and furniture. Flat objects
    (under 5 cm high, e.g. rugs) are drawn faint and listed unnumbered. World metres, north up. Returns ax.
    """
    from matplotlib.patches import Patch, Polygon

    ax = _axes(ax, figsize=(10, 6))
    objects = scene.objects_on_level(level)
    numbers: dict[str, int] = {}
    for o in objects:
        if o.size[2] >= 0.05 and o.category not in numbers:
            numbers[o.category] = len(numbers) + 1
    rooms = {}
    for room in (r for r in scene.rooms if r["level"] == level):
        rooms[room["type"]] = ROOM_COLORS.get(room["type"], "#eeeeee")
        ax.add_patch(Polygon(room["polygon"], closed=True, facecolor=rooms[room["type"]], edgecolor="none"))
        x, y = _room_label_spot(room["polygon"], [o.footprint() for o in objects if o.room == room["id"]])
        ax.text(x, y, room["type"], ha="center", va="center", fontsize=8, style="italic", color="#333333",
                zorder=5, bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))
    for wall in (w for w in scene.walls if w["level"] == level):
        ax.add_patch(Polygon(wall["polygon"], closed=True, facecolor="black", edgecolor="none"))
    for d in (d for d in scene.doors if d["level"] == level and doors):
        ax.plot(*d["center"], marker="|" if d["axis"] == "x" else "_", color="#c0392b", ms=9, mew=2)
    colour = {}
    for o in objects:
        colour[o.category] = category_color(o.category)[:3] / 255 if _in_catalogue(o.category) else (0.5,) * 3
        flat = o.size[2] < 0.05
        ax.add_patch(Polygon(o.footprint(), closed=True, facecolor=colour[o.category], edgecolor="k", lw=0.4,
                             alpha=0.4 if flat else 0.9, zorder=1 if flat else 2))
    placed = []                                                      # (2,) world points of numbers drawn
    for o in sorted((o for o in objects if o.size[2] >= 0.05), key=lambda o: o.size[0] * o.size[1]):
        long = np.array([np.cos(o.yaw), np.sin(o.yaw)]) * o.size[0] if o.size[0] >= o.size[1] else \
            np.array([-np.sin(o.yaw), np.cos(o.yaw)]) * o.size[1]     # the box's long side, world frame
        spots = [o.center[:2] + f * long for f in (0.0, 0.3, -0.3)]  # a thing on top of it keeps the middle
        spot = next((q for q in spots if all(np.linalg.norm(q - p) > 0.3 for p in placed)), spots[0])
        placed.append(spot)
        _white_number(ax, spot[0], spot[1], str(numbers[o.category]))
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    first = ax.legend(handles=[Patch(color=c, label=t) for t, c in rooms.items()], fontsize=legend_fontsize,
                      loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, title="rooms")
    ax.add_artist(first)
    keyed = [Patch(facecolor=colour[c], edgecolor="k", lw=0.4, label=f"{n:2d} {c.replace('_', ' ')}")
             for c, n in numbers.items()]
    keyed += [Patch(facecolor=colour[c], alpha=0.4, label=f"    {c.replace('_', ' ')} (flat)")
              for c in dict.fromkeys(o.category for o in objects) if c not in numbers]
    ax.legend(handles=keyed, fontsize=legend_fontsize, loc="upper left", frameon=False, title="objects",
              bbox_to_anchor=(1.01, 1.0 - 0.06 * (len(rooms) + 2)), ncol=1 if len(keyed) <= 16 else 2,
              columnspacing=0.8, handlelength=1.2)
    return ax


def plot_navmap_layers(navmap, ax=None, title: str = "", free: bool = True):
    """A navigable map's layers: obstacles of the height band black, no floor grey, walkable white, and
    (free=True) the navigable space after the agent-radius erosion in green. World metres. Returns ax."""
    ax = _axes(ax)
    raw = np.where(navmap.occupied, 0, np.where(navmap.walkable, 255, 128))
    ax.imshow(raw, cmap="gray", vmin=0, vmax=255, extent=navmap.frame.extent)
    if free:
        ax.imshow(np.ma.masked_where(~navmap.free, navmap.free), cmap="Greens", vmin=0, vmax=1.5, alpha=0.6,
                  extent=navmap.frame.extent)
    ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def plot_object_goal_map(scene, navmap, goals, ax=None, label_dropped: bool = True, arrow_scale: float = 60):
    """Object goals on a navigable map: kept objects outlined blue with their viewpoints as arrows (facing
    the object), dropped ones outlined red and, with `label_dropped`, named with their reason in boxes
    set off from the object, drawn above the arrows. goals: an ObjectGoalSet. Returns ax."""
    ax = plot_navmap_layers(navmap, ax)
    why = {i: r for r, ids in goals.dropped.items() for i in ids}
    for g in goals.goals:
        vp = g.viewpoints
        ax.quiver(vp[:, 0], vp[:, 1], np.cos(vp[:, 2]), np.sin(vp[:, 2]), color="tab:blue", scale=arrow_scale,
                  width=0.002, alpha=0.7, zorder=3)
    x0, x1, y0, y1 = navmap.frame.extent
    for o in scene.objects_on_level(navmap.level):
        fp = np.vstack([o.footprint(), o.footprint()[:1]])
        dropped = o.id in why
        ax.plot(fp[:, 0], fp[:, 1], "-", color="tab:red" if dropped else "tab:blue", lw=1.6 if dropped else 1,
                zorder=4)
        if dropped and label_dropped:
            # set the label off towards the middle of the map, so it stays inside the axes
            dx = 30 if o.center[0] < (x0 + x1) / 2 else -30
            dy = 30 if o.center[1] < (y0 + y1) / 2 else -30
            ax.annotate(f"{o.category.replace('_', ' ')}\n({why[o.id]})", o.center[:2], xytext=(dx, dy),
                        textcoords="offset points", ha="center", va="center", fontsize=7, color="tab:red",
                        zorder=8, bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="tab:red", lw=0.8),
                        arrowprops=dict(arrowstyle="-", color="tab:red", lw=0.8))
    return ax


def plot_agent_frame(ax, pose, length: float = 0.35):
    """The agent frame at a world pose [x, y, yaw] (m, rad): x forward as a red arrow, y left as a green one."""
    x, y, yaw = (float(v) for v in pose[:3])
    ax.arrow(x, y, length * np.cos(yaw), length * np.sin(yaw), color="tab:red", width=0.02, zorder=6)
    ax.arrow(x, y, -length * np.sin(yaw), length * np.cos(yaw), color="tab:green", width=0.02, zorder=6)
    return ax


# ---------------------------------------------------------------- notebook 06: planner samples on the plan
def plot_planner_samples_on_plan(ax, policy, floor_plan, episode, arrays, goal_xy=None, title: str = "",
                                 n: int = 30, stops: int = 3, seed: int = 0, horizon: int = 16) -> float:
    """Draw a planner's samples at `stops` points of a recorded episode on its floor plan; returns the mean
    distance (m) from the samples' end points to where the expert is `horizon` waypoints later.

    policy: a `models.policy.PlannerPolicy`; floor_plan: the level's `FloorPlan`; episode: its `Episode`;
    arrays: the episode's `load_episode_npz` dict (poses (N, 3) world, rgb, depth in mm, goal_rgb if any);
    goal_xy: (2,) world goal given to the planner, or None (object and image goals as ThreeDiff is
    evaluated). At each stop the policy starts afresh and is first shown the frame `history_stride`
    waypoints back (its walked path), then samples n trajectories (agent frame, drawn in world metres).
    Draws the plan (walls black), the expert path (dashed), the route the plan view computes (blue, only
    with a goal position), the samples (orange), the agent (red dots) and the goal (green star).
    """
    from .geometry.frames import to_world_frame
    from .models.policy import Task
    import torch

    P = arrays["poses"].astype(float)
    depth = arrays["depth"] / 1000.0
    task = Task(episode.goal_type, floor_plan, goal_xy=goal_xy, category=episode.category or None,
                goal_image=arrays.get("goal_rgb"))
    (x0, y1), (H, W), r = floor_plan.frame.origin, floor_plan.image.shape, floor_plan.frame.resolution
    ax.imshow(floor_plan.image, cmap="gray", extent=[x0, x0 + W * r, y1 - H * r, y1])
    ax.plot(P[:, 0], P[:, 1], "k--", lw=1, label="expert path")
    g = torch.Generator().manual_seed(seed)
    errors, back = [], policy.config.history_stride
    for j, i in enumerate(np.linspace(back, len(P) - horizon - 1, stops).astype(int)):
        state = policy.reset(task)
        if j == 0 and state.route is not None:
            route = state.route.path(P[0, :2], lookahead=50.0)
            ax.plot(route[:, 0], route[:, 1], "-", color="tab:blue", lw=1.2, label="route (plan only)")
        _, feats = policy.conditions([state], [(arrays["rgb"][i - back], depth[i - back], P[i - back])])
        policy.observe(state, feats[0], P[i - back], depth[i - back])
        w = policy.sample(state, arrays["rgb"][i], depth[i], P[i], n, g)             # (n, T, 2) agent frame
        for k, s in enumerate(w):
            s_w = to_world_frame(s, P[i])                                            # (T, 2) world m
            ax.plot(s_w[:, 0], s_w[:, 1], "-", color="tab:orange", lw=0.6, alpha=0.5,
                    label=f"{n} samples" if j == k == 0 else None)
        errors.append(np.linalg.norm(to_world_frame(w[:, -1], P[i]) - P[i + horizon, :2], axis=1).mean())
        ax.plot(*P[i, :2], "o", color="tab:red", ms=5, label="agent" if j == 0 else None)
    ax.plot(*np.asarray(episode.goal)[:2], "*", color="tab:green", ms=14, label="goal")
    ax.set_title(f"{title}\nend points {np.mean(errors):.2f} m from the expert's", fontsize=9)
    ax.set_aspect("equal")
    return float(np.mean(errors))


# ---------------------------------------------------------------- notebook 07: training curves, recipe search


def plot_first_trajectories(floor_plan, starts, goal_xy, trajectories: dict, ax=None, title: str = ""):
    """The paper's qualitative figure (§6.2) on one plan: each planner's mean first trajectory from every start.

    starts: (S, 3) world poses; goal_xy: (2,) world m; trajectories: {name: (S, T, 2) world m}, the first
    drawn solid, the others dashed (the paper's ThreeDiff solid, w/o F dashed). Returns the axes.
    """
    ax = plot_overview(floor_plan, ax=ax, viewpoints=False)
    starts = np.asarray(starts, float)
    for (name, trajs), colour, style in zip(trajectories.items(), ("tab:blue", "tab:orange", "tab:purple"),
                                             ("-", "--", ":")):
        for s, t in zip(starts, trajs):
            ax.plot(*np.vstack([s[:2], t]).T, color=colour, ls=style, lw=2)
        ax.plot([], [], color=colour, ls=style, lw=2, label=name)
    ax.plot(*starts[:, :2].T, "k.", ms=8, label="starts")
    ax.plot(*goal_xy, "*", color="tab:green", mec="k", ms=15, label="goal")
    if title:
        ax.set_title(title)


# ----------------------------------------------------------------------------- keyed pictures for the notebooks


# the pictures of results live in result_plots; these names stay reachable as plots.NAME
from .result_plots import (CATEGORICAL_SWEEPS, plot_recipe_intervals, plot_sweep, plot_sweeps,  # noqa: E402,F401
                           plot_training_curves)
