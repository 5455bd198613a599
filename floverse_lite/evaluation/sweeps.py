"""Robustness sweeps: one setting of the evaluation varied, everything else fixed (the kit's §6 addition).

Each sweep is a list of values for one knob of `EvalConfig`:
- "pose_xy": noise on the believed position, metres (std per axis);
- "pose_yaw": noise on the believed yaw, degrees;
- "plan_shift": the plan moved along +x, metres;
- "plan_rotate": the plan rotated about its centre, degrees;
- "plan_scale": the plan scaled about its centre;
- "plan_preset": the kit's plan (0) or the paper preset's, doors closed (1).
Value 0 (1 for the scale) is the unperturbed evaluation: every curve starts at
the same episodes as the headline run. `run_sweep` evaluates an agent at every
value into OUT/<sweep>/<value>/ (resumable like any evaluation) and returns
the curve as rows {value, n, sr, sr_ci95, spl, collisions_mean}.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from .. import validate
from .runner import EvalConfig, evaluate

SWEEPS = {
    "pose_xy": (0.0, 0.1, 0.25, 0.5),
    "pose_yaw": (0.0, 5.0, 10.0, 20.0),
    "plan_shift": (0.0, 0.25, 0.5, 1.0),
    "plan_rotate": (0.0, 2.0, 5.0, 10.0),
    "plan_scale": (0.9, 0.95, 1.0, 1.05, 1.1),
    "plan_preset": (0, 1),
}
UNITS = {"pose_xy": "m", "pose_yaw": "deg", "plan_shift": "m", "plan_rotate": "deg", "plan_scale": "x",
         "plan_preset": "0 kit / 1 paper"}


def sweep_config(base: EvalConfig, sweep: str, value: float) -> EvalConfig:
    """`base` with one knob set to `value` (in the sweep's unit, see the module docstring)."""
    p = base.protocol
    if sweep == "pose_xy":
        return replace(base, protocol=replace(p, pose_noise_xy=float(value)))
    if sweep == "pose_yaw":
        return replace(base, protocol=replace(p, pose_noise_yaw=math.radians(value)))
    if sweep == "plan_shift":
        return replace(base, plan_shift=float(value))
    if sweep == "plan_rotate":
        return replace(base, plan_rotate=math.radians(value))
    if sweep == "plan_scale":
        return replace(base, plan_scale=float(value))
    if sweep == "plan_preset":
        return replace(base, plan="paper" if value else "kit")
    raise validate.unknown_name("sweep", sweep, sorted(SWEEPS))


def run_sweep(agent, scenes_dir, out_dir, sweep: str, base: EvalConfig | None = None, values=None,
              workers: int = 1, progress: bool = False, label: str | None = None, batch: int = 1) -> list[dict]:
    """Evaluate `agent` at every value of `sweep`; returns the curve (one row per value).

    batch: episodes a learned agent runs in lock-step (`runner.evaluate`; the same records on one machine,
    faster)."""
    base = base or EvalConfig()
    rows = []
    for v in values if values is not None else SWEEPS[sweep]:
        s = evaluate(agent, scenes_dir, Path(out_dir) / sweep / f"{v:g}", sweep_config(base, sweep, v),
                     workers=workers, progress=progress, label=label, batch=batch)
        for g, t in s["by_goal_type"].items():
            rows.append({"sweep": sweep, "value": v, "goal_type": g, "n": t["n"], "sr": t["sr"],
                         "sr_ci95": t["sr_ci95"], "spl": t["spl"], "collisions_mean": t["collisions_mean"],
                         "failures": t["failures"]})
    return rows


def load_curve(folder, sweep: str, zero_records: list[dict] | None = None, goal_type: str = "point") -> list[dict]:
    """A sweep's curve from its evaluation folders FOLDER/<sweep>/<value>/ (summary.json as `run_sweep` writes
    it, or the records where there is none).

    zero_records: episode records of the unperturbed run on the same scenes and episodes; they give the
    curve's point at the unperturbed value when the sweep did not run it itself.
    """
    import json

    from .metrics import summarize
    from .runner import folder_records

    rows = []
    base = Path(folder) / sweep
    for d in sorted(base.iterdir()) if base.is_dir() else []:
        f = d / "summary.json"
        if f.is_file():
            t = json.loads(f.read_text())["by_goal_type"].get(goal_type)
        else:                                   # records without a summary (a run stopped before writing it)
            records = [r for r in folder_records(d) if r["goal_type"] == goal_type]
            t = summarize(records) if records else None
        if t:
            rows.append({"value": float(d.name), **{k: t[k] for k in ("n", "sr", "sr_ci95", "spl",
                                                                       "collisions_mean", "failures")}})
    unperturbed = 1.0 if sweep == "plan_scale" else 0.0
    if zero_records and not any(r["value"] == unperturbed for r in rows):
        t = summarize([r for r in zero_records if r["goal_type"] == goal_type])
        rows.append({"value": unperturbed, **{k: t[k] for k in ("n", "sr", "sr_ci95", "spl", "collisions_mean",
                                                                 "failures")}})
    return sorted(rows, key=lambda r: r["value"])


def point_records(folder) -> dict:
    """{(sweep, value): episode records} of one agent's sweep folder FOLDER/<sweep>/<value>/ (as `run_sweep`
    and `reproduce` write it; bundled .jsonl.gz records too). FOLDER/zero/0/ is the unperturbed run, keyed
    ("zero", 0.0)."""
    from .runner import folder_records

    out = {}
    for sweep_dir in sorted(p for p in Path(folder).iterdir() if p.is_dir()) if Path(folder).is_dir() else []:
        for d in sorted((p for p in sweep_dir.iterdir() if p.is_dir()), key=lambda p: float(p.name)):
            records = [r for r in folder_records(d) if r["goal_type"] == "point"]
            if records:
                out[(sweep_dir.name, float(d.name))] = records
    return out


def curves_from_folder(folder) -> dict:
    """{sweep: {agent: curve rows}} from FOLDER/<agent>/<sweep>/<value>/ (`load_curve` per agent and sweep);
    each curve's unperturbed point is FOLDER/<agent>/zero/0/, the run on the same episodes without a change."""
    from .runner import folder_records

    curves = {}
    for agent in sorted(p for p in Path(folder).iterdir() if p.is_dir()) if Path(folder).is_dir() else []:
        zero = folder_records(agent / "zero" / "0") or None
        for sweep in sorted(p.name for p in agent.iterdir() if p.is_dir() and p.name != "zero"):
            curves.setdefault(sweep, {})[agent.name] = load_curve(agent, sweep, zero)
    return curves
