"""Pictures of results: robustness sweeps, training curves, recipe intervals (matplotlib).

The figures the results pages and notebooks 07, 10 and 10b draw from records; `plots` holds the pictures of
scenes, plans and trajectories (and re-exports these); `_axes` is both modules' way to make an axes. SR is drawn in
percent with its 95% interval.
"""
from __future__ import annotations

import numpy as np


def _axes(ax, figsize=(7, 5), projection=None):
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=figsize)
    return fig.add_subplot(111, projection=projection)


CATEGORICAL_SWEEPS = {"plan_preset": ("kit plan", "paper preset\n(doors closed)")}


def plot_sweep(curves: dict, ax=None, sweep: str = "", unit: str = "", legend: bool = True):
    """SR (%) with 95% intervals against a sweep's value, one colour per agent.

    curves: {agent name: rows of `evaluation.sweeps.run_sweep` for one goal type}. A continuous sweep is drawn
    as lines with shaded intervals; a categorical one (`CATEGORICAL_SWEEPS`: the plan preset, 0 or 1) as grouped
    bars with error bars, since a line between its two settings would mean nothing.
    """
    ax = _axes(ax, figsize=(4.5, 3.2))
    names = list(curves)
    for k, name in enumerate(names):
        rows = sorted(curves[name], key=lambda r: r["value"])
        v = np.array([r["value"] for r in rows], float)
        sr = np.array([100 * r["sr"] for r in rows])
        lo = np.array([100 * r["sr_ci95"][0] for r in rows])
        hi = np.array([100 * r["sr_ci95"][1] for r in rows])
        if sweep in CATEGORICAL_SWEEPS:
            width = 0.8 / max(1, len(names))
            x = v + (k - (len(names) - 1) / 2) * width
            ax.bar(x, sr, width, label=name, color=f"C{k}", yerr=np.vstack([sr - lo, hi - sr]), capsize=2,
                   error_kw={"lw": 0.8})
        else:
            ax.plot(v, sr, "o-", label=name, lw=1.5, ms=4, color=f"C{k}")
            ax.fill_between(v, lo, hi, color=f"C{k}", alpha=0.15, lw=0)
    if sweep in CATEGORICAL_SWEEPS:
        ax.set_xticks(range(len(CATEGORICAL_SWEEPS[sweep])), CATEGORICAL_SWEEPS[sweep], fontsize=7)
        ax.set_xlabel(sweep)
    else:
        ax.set_xlabel(f"{sweep} ({unit})" if unit else sweep)
    ax.set_ylabel("SR (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(fontsize=7)
    return ax


def plot_sweeps(curves: dict, units: dict, panel_width: float = 2.9):
    """Every sweep in one row of panels with one legend below them, outside the data.

    curves: {sweep: {agent name: rows}} (as `plot_sweep` takes per sweep); units: {sweep: unit}.
    Returns the figure.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(panel_width * len(curves), 2.9), squeeze=False,
                             sharey=True)
    for ax, (sweep, by_agent) in zip(axes[0], curves.items()):
        plot_sweep(by_agent, ax, sweep, units.get(sweep, ""), legend=False)
    for ax in axes[0][1:]:
        ax.set_ylabel("")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig



def plot_training_curves(rows, title: str = "", straight: float | None = None):
    """A training log's curves: training and held-out epsilon-MSE (log scale, plain tick labels) and the held-out
    cosine between a sampled and the expert trajectory. rows: `train.trainer.read_log` dicts; straight: a
    reference cosine drawn dashed (e.g. going straight ahead at the expert's pace). Returns the figure."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogLocator, NullFormatter, StrMethodFormatter

    step = [r["step"] for r in rows]
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.2))
    axs[0].plot(step, [r["loss"] for r in rows], ".-", label="training (raw weights, mean since last row)")
    axs[0].plot(step, [r["heldout_loss"] for r in rows], ".-", label="held out (EMA weights, fixed draw)")
    axs[0].set_yscale("log")
    axs[0].yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 1.5, 2.0, 3.0, 5.0, 7.0), numticks=30))
    axs[0].yaxis.set_major_formatter(StrMethodFormatter("{x:g}"))
    axs[0].yaxis.set_minor_formatter(NullFormatter())
    axs[0].set_xlabel("step"); axs[0].set_ylabel("epsilon MSE (log scale)"); axs[0].legend(fontsize=8)
    axs[0].grid(alpha=0.3, which="major")
    axs[1].plot(step, [r["heldout_cosine"] for r in rows], ".-", color="tab:green", label="sampled vs expert")
    if straight is not None:
        axs[1].axhline(straight, color="grey", ls="--", lw=1, label="straight ahead at 0.1 m/step vs expert")
    axs[1].set_xlabel("step"); axs[1].set_ylabel("held-out cosine"); axs[1].set_ylim(-0.2, 1.0)
    axs[1].legend(fontsize=8, loc="lower right"); axs[1].grid(alpha=0.3)
    fig.suptitle(title); fig.tight_layout()
    return fig


def plot_recipe_intervals(rows: dict, names: list, highlight: str | None = None,
                          goals=(("point", "PointNav"), ("object", "ObjectNav"), ("image", "ImageNav"))):
    """SR (%) with its 95 % Wilson interval of each development run, one row per run and a panel per goal type.

    rows: {name: `evaluation.development.recipe_row(...)`}; names: the rows in order (top first); highlight:
    the row drawn red. A goal type a run did not evaluate is left empty in its panel. Returns the figure."""
    import matplotlib.pyplot as plt

    from .evaluation.metrics import wilson_interval

    fig, axs = plt.subplots(1, len(goals), figsize=(13, 0.32 * len(names) + 1.2), sharey=True)
    for ax, (goal, heading) in zip(np.atleast_1d(axs), goals):
        for j, n in enumerate(names):
            rs = [r for r in rows[n]["records"] if r["goal_type"] == goal]
            if not rs:
                continue
            k = sum(r["success"] for r in rs)
            lo, hi = wilson_interval(k, len(rs))
            sr = k / len(rs)
            ax.errorbar(100 * sr, j, xerr=[[100 * (sr - lo)], [100 * (hi - sr)]], fmt="o", capsize=3,
                        color="tab:red" if n == highlight else "tab:blue")
        ax.set_xlim(0, 100); ax.set_xlabel("SR (%), 95% interval"); ax.set_title(f"{heading}, development apartments")
        ax.grid(axis="x", alpha=0.3)
    first = np.atleast_1d(axs)[0]
    first.set_yticks(range(len(names)), names, fontsize=8)
    first.invert_yaxis()
    fig.tight_layout()
    return fig
