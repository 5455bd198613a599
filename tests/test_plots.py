"""Pictures of large rasters: `plots.screen_raster` cuts them to screen size without losing walls."""
import numpy as np

from floverse_lite.geometry.grid import GridFrame
from floverse_lite.plots import screen_raster


def test_screen_raster_keeps_thin_walls_and_the_extent():
    frame = GridFrame(0.01, (-10.0, 6.0), (1151, 2501))         # 25 x 11.5 m at 1 cm
    plan = np.full(frame.shape, 255, np.uint8)
    plan[:, 1234] = 0                                           # a 1-px wall
    plan[600, :] = 0
    small, extent = screen_raster(plan, frame, 1000)
    assert max(small.shape) <= 1000 and small.shape == (384, 834)   # k = 3: ceil(1151/3), ceil(2501/3)
    assert (small[:, 1234 // 3] == 0).all() and (small[600 // 3, :] == 0).all()
    assert (small == 0).sum() == small.shape[0] + small.shape[1] - 1          # nothing else turned black
    x0, x1, y0, y1 = extent
    fx0, fx1, fy0, fy1 = frame.extent
    assert x0 == fx0 and y1 == fy1 and x1 >= fx1 and y0 <= fy0 and np.isclose(x1 - x0, 834 * 0.03)
    free = np.zeros(frame.shape, np.float32)
    free[:301, :301] = 1.0                                      # block row 100 is one third free
    share, _ = screen_raster(free, frame, 1000, "mean")
    assert share[:100, :100].min() == 1.0 and share[101:, 101:].max() == 0.0 and np.isclose(share[100, 50], 1 / 3)
    same, ext = screen_raster(plan[:500, :800], GridFrame(0.01, (0.0, 5.0), (500, 800)), 1000)
    assert same.shape == (500, 800) and ext == GridFrame(0.01, (0.0, 5.0), (500, 800)).extent


def _curve(values, srs):
    return [{"value": v, "sr": s, "sr_ci95": (max(0.0, s - 0.1), min(1.0, s + 0.1)), "n": 40} for v, s in
            zip(values, srs)]


def test_sweep_figure_draws_the_preset_as_bars_and_one_legend_outside():
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from floverse_lite.plots import plot_sweeps

    curves = {"pose_xy": {"a": _curve((0, 0.25, 0.5), (0.9, 0.5, 0.4)), "b": _curve((0, 0.25, 0.5), (0.2, 0.1, 0.1))},
              "plan_preset": {"a": _curve((0, 1), (0.9, 0.0)), "b": _curve((0, 1), (0.2, 0.05))}}
    fig = plot_sweeps(curves, {"pose_xy": "m"})
    line_ax, bar_ax = fig.axes
    assert len(line_ax.lines) == 2 and not [p for p in line_ax.patches if isinstance(p, Rectangle)]
    bars = [p for p in bar_ax.patches if isinstance(p, Rectangle)]
    assert len(bars) == 4                                  # two settings x two agents, no line between settings
    assert sorted(round(b.get_height()) for b in bars) == [0, 5, 20, 90]
    assert line_ax.get_legend() is None and bar_ax.get_legend() is None and len(fig.legends) == 1
    # the legend sits below every panel, so it covers no data
    fig.canvas.draw()
    legend_top = fig.legends[0].get_window_extent().y1
    assert all(legend_top <= ax.get_window_extent().y0 for ax in fig.axes)
    plt.close(fig)


def test_keyed_top_view_numbers_every_object_once_and_keys_every_category():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from floverse_lite import samples
    from floverse_lite.plots import _room_label_spot, plot_scene_keyed

    scene = samples.load_sample_scene("apartment_0000")
    fig, ax = plt.subplots()
    plot_scene_keyed(scene, ax=ax)
    standing = [o for o in scene.objects if o.size[2] >= 0.05]
    numbers = [t for t in ax.texts if t.get_text().isdigit()]
    assert len(numbers) == len(standing)                        # one number per standing object
    cats = list(dict.fromkeys(o.category for o in standing))
    key = [t.get_text() for t in ax.get_legend().get_texts()]
    assert [k.split(" ", 1)[1] if k.strip()[0].isdigit() else None for k in map(str.strip, key)][:len(cats)] == \
        [c.replace("_", " ") for c in cats]                     # the key lists the categories in number order
    assert {t.get_text() for t in ax.texts} >= {r["type"] for r in scene.rooms}   # every room is named
    room = scene.rooms[2]                                       # the dining room: a table ringed by chairs
    boxes = [o.footprint() for o in scene.objects if o.room == room["id"]]
    x, y = _room_label_spot(room["polygon"], boxes)
    from matplotlib.path import Path
    assert Path(np.asarray(room["polygon"])).contains_point((x, y))
    assert not any(Path(b).contains_point((x, y)) for b in boxes)   # the name covers no furniture
    plt.close(fig)
