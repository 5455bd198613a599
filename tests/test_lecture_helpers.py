"""The helpers notebooks 06, 07 and 11 call: planner samples on a plan, training curves, the recipe figure,
and the rounded timings."""
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from floverse_lite import plots, samples  # noqa: E402
from floverse_lite.notebook import median_call_seconds, rounded_ms  # noqa: E402


def test_rounded_ms_keeps_two_significant_figures():
    assert rounded_ms(0.00034) == "≈ 0.3 ms"
    assert rounded_ms(0.0132) == "≈ 13 ms"
    assert rounded_ms(0.1456) == "≈ 150 ms"
    assert rounded_ms(1.234) == "≈ 1200 ms"


def test_median_call_seconds_returns_the_last_value_and_a_median():
    calls = []
    t, out = median_call_seconds(lambda: calls.append(1) or len(calls), 5)
    assert out == 5 and len(calls) == 5 and 0.0 <= t < 1.0


def test_training_curves_label_the_log_axis_with_plain_numbers():
    rows = [{"step": s, "loss": 0.2 / s ** 0.5, "heldout_loss": 0.1 / s ** 0.5, "heldout_cosine": 0.9}
            for s in range(100, 1100, 100)]
    fig = plots.plot_training_curves(rows, "t", straight=0.92)
    fig.canvas.draw()
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels() if t.get_text()]
    lo, hi = fig.axes[0].get_ylim()
    shown = [float(t) for t in labels if lo <= float(t) <= hi]
    assert len(shown) >= 3 and all("10^" not in t and "$" not in t for t in labels)
    plt.close(fig)


def test_recipe_intervals_draw_one_row_per_run_and_skip_goals_not_run():
    rec = lambda g, s: {"goal_type": g, "success": s}
    rows = {"a": {"records": [rec("point", True), rec("point", False)]},
            "b": {"records": [rec("point", True), rec("object", True)]}}
    fig = plots.plot_recipe_intervals(rows, ["a", "b"], highlight="b")
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ["a", "b"]
    assert len(fig.axes[1].containers) == 1 and len(fig.axes[2].containers) == 0   # only b ran ObjectNav
    plt.close(fig)


@pytest.mark.skipif(not samples.THREEDIFF_CHECKPOINT.is_file(), reason="needs the bundled planner")
def test_planner_samples_on_plan_returns_the_end_point_error():
    from floverse_lite.data.collect import load_episode_npz
    from floverse_lite.geometry.floorplan import FloorPlan
    from floverse_lite.models.policy import PlannerPolicy
    from floverse_lite.sim.episode import Episode

    d = samples.SAMPLES_DIR / "dataset" / "scenes" / "apartment_0012"
    ep = Episode.from_json(json.loads((d / "episodes.jsonl").read_text().splitlines()[0]))
    arrays = load_episode_npz(d / "episodes" / f"{ep.episode_id}.npz")
    policy = PlannerPolicy.load(samples.THREEDIFF_CHECKPOINT)
    fig, ax = plt.subplots()
    err = plots.plot_planner_samples_on_plan(ax, policy, FloorPlan.load(d / "floorplan_0.png"), ep, arrays,
                                             np.asarray(ep.goal), "t", n=4, stops=2)
    assert np.isfinite(err) and 0.0 <= err < 3.0                # metres, 16 waypoints (1.6 m) ahead
    names = ax.get_legend_handles_labels()[1]
    assert {"expert path", "4 samples", "agent", "goal", "route (plan only)"} <= set(names)
    plt.close(fig)
