"""Markdown tables of evaluation results in the layout of the paper's Tables 2 to 7 beside its numbers: the
plan (2), joint masking (3), PointNav baselines (4), ImageNav and ObjectNav baselines (5), sequences of goals
(6, GOAT-Bench's setting, `sequence_table`) and the refiner (7).

`paper_tables(rows)` assembles all of them, as `reproduce` writes them to results.md; the
functions below it draw one table each.

A result is an evaluation folder's summary.json (`runner.write_summary`). A
cell reads "SR [95% interval] / SPL" in percent with the episode count; a
row of the paper's numbers follows each of the kit's rows that has one. The
paper's rows are its HM3D / Gibson 4+ figures (REFERENCE §4): they are there to
compare trends, not values (other scenes, other scale). Privileged settings
(an oracle map, the goal position given, the oracle fallback) are named in
the row label.
"""
from __future__ import annotations

import json
from pathlib import Path

from .metrics import DIFFICULTY_BINS, paired, summarize_by
from .variants import EXTRA_ROWS, FRAME, JOINT, NO_REFINER, title

GOALS = (("point", "PointNav"), ("image", "ImageNav"), ("object", "ObjectNav"))
BASELINE_ROWS = (("straight", "Straight line to the goal"), ("astar-plan", "A* on the floor plan"),
                 ("astar-plan-depth", "A* on plan + depth"),
                 ("astar-plan-depth-trust", "A* trusting depth over the plan"),
                 ("astar-oracle", "A* oracle, upper bound"))
# the other classical rows of object and image goals (Table 5, beside A* trusting depth, which searches too)
SEARCH_ROWS = (("explorer", "Explorer (plan rooms, then frontiers)"),
               ("astar-oracle-goal", "A* oracle told the goal's position, upper bound"))

# The paper's SR / SPL in percent (HM3D; Table 4 also Gibson 4+), by table and row.
PAPER = {
    "table2": {"ThreeDiff w/o F": {"point": (25.8, 25.6), "image": (22.6, 18.4), "object": (20.9, 16.5)},
               "ThreeDiff": {"point": (42.0, 36.6), "image": (28.9, 22.4), "object": (28.6, 22.3)}},
    "table3": {"Point-only": {"point": (42.1, 38.9)}, "Image-only": {"image": (25.4, 20.7)},
               "Object-only": {"object": (24.3, 19.9)},
               "ThreeDiff": {"point": (42.0, 36.6), "image": (28.9, 22.4), "object": (28.6, 22.3)}},
    "table4": {"DD-PPO": {"point": (13.7, 7.0)}, "FloDiff (pretrain)": {"point": (23.7, 17.8)},
               "FloDiff (finetune)": {"point": (27.7, 21.1)}, "ThreeDiff": {"point": (38.1, 32.5)}},
    "table5": {"ZSON": {"object": (7.2, 1.1)}, "NoMaD (pretrain)": {"image": (15.4, 10.9)},
               "NoMaD (finetune)": {"image": (22.8, 17.0)},
               "ThreeDiff": {"image": (28.9, 22.4), "object": (28.6, 22.3)}},
    # GOAT-Bench val-seen, each goal of a sequence one trial
    "table6": {"RL Monolithic": {"image": (11.7, 7.3), "object": (25.7, 13.7)},
               "RL Skill Chain": {"image": (42.2, 18.0), "object": (25.8, 17.0)},
               "Modular GOAT": {"image": (27.9, 19.5), "object": (29.4, 17.0)},
               "ThreeDiff": {"image": (31.0, 25.6), "object": (34.5, 30.8)}},
    "table7": {"w/o refiner": {"point": (34.3, 29.2), "image": (27.7, 21.4), "object": (25.3, 19.4)},
               "ThreeDiff": {"point": (42.0, 36.4), "image": (28.9, 22.4), "object": (28.6, 22.3)}},
}
PAPER["table7"][EXTRA_ROWS[JOINT]] = PAPER["table7"]["ThreeDiff"]
PAPER["table7"][EXTRA_ROWS[FRAME]] = PAPER["table7"]["ThreeDiff"]
T5_GOALS = (("image", "ImageNav"), ("object", "ObjectNav"))       # the paper's Tables 5 and 6 columns
T5_LEARNED = ("ThreeDiff w/o F", "ThreeDiff", "ThreeDiff, seen-obstacle check")   # Table 5's learned rows
TITLES = {"table2": "Table 2: the floor plan (ThreeDiff vs w/o F)",
          "table3": "Table 3: single-modality training vs joint masking",
          "table4": "Table 4: baselines on PointNav (paper: HM3D)",
          "table5": "Table 5: baselines on ImageNav and ObjectNav (no goal position given; w/o F stands in for NoMaD)",
          "table7": "Table 7: the refiner",
          "goal given": "Object and image goals with the goal position given (classical agents need it)",
          "tried": "What was tried on the learned planner (PointNav)",
          "views": "The floor-plan views (the kit's ablation)"}


def load_summary(path) -> dict | None:
    """summary.json of an evaluation folder (or the file itself); None when it does not exist."""
    p = Path(path)
    p = p / "summary.json" if p.is_dir() else p
    return json.loads(p.read_text()) if p.is_file() else None


def rows_from_folder(eval_dir) -> dict:
    """{agent: {"by_goal_type": {goal: summary}, "labels": ...}} from eval_dir/<goal>/<agent>/summary.json."""
    rows = {}
    for goal_dir in sorted(p for p in Path(eval_dir).glob("*") if p.is_dir()):
        for agent_dir in sorted(p for p in goal_dir.iterdir() if p.is_dir()):
            s = load_summary(agent_dir)
            if s is None:
                continue
            r = rows.setdefault(agent_dir.name, {"by_goal_type": {}, "labels": dict(s.get("labels", {}))})
            r["by_goal_type"].update(s.get("by_goal_type", {}))
            # a privileged input used on any goal type marks the row (the detector: object goals only)
            r["labels"].update({k: True for k, v in s.get("labels", {}).items() if v is True})
    return rows


def cell(s: dict | None) -> str:
    if not s or not s.get("n"):
        return "-"
    lo, hi = s["sr_ci95"]
    return f"{100 * s['sr']:.1f} [{100 * lo:.0f}-{100 * hi:.0f}] / {100 * s['spl']:.1f} (n={s['n']})"


def label(name: str, summary: dict | None, goals=None) -> str:
    """The row name plus the privileged settings its results used (the detector's only in a table with object
    goals: `goals`, its (goal, column) pairs; None: any table)."""
    lab = dict((summary or {}).get("labels", {}))
    if goals is not None and "object" not in dict(goals):
        lab.pop("privileged_detector", None)
    marks = [t for k, t in (("privileged_map", "true map"), ("goal_position_given", "goal position given"),
                            ("oracle_recovery", "oracle fallback"),
                            ("privileged_detector", "privileged detector on object goals")) if lab.get(k)]
    if lab.get("sampler"):        # present only off the paper's DDPM in all trained steps
        steps = lab.get("denoise_steps")
        marks.append(f"{lab['sampler'].upper()}" + (f", {steps} steps" if steps else ""))
    if lab.get("n_samples"):      # present only off the paper's 30 samples
        marks.append(f"{lab['n_samples']} samples")
    return name + (f" ({', '.join(marks)})" if marks else "")


def results_table(table: str, rows: list[tuple[str, dict | None]], goals=GOALS, reported=()) -> str:
    """A Markdown table: `rows` = [(row name, summary or None)], each followed by the paper's row if any, then
    the paper's rows named in `reported` (methods the kit does not run)."""
    head = "| method | " + " | ".join(f"{g} SR [95%] / SPL" for _, g in goals) + " |"
    out = [f"**{TITLES.get(table, table)}**", "", head, "|" + "---|" * (len(goals) + 1)]
    paper = PAPER.get(table, {})
    for name, s in rows:
        by = (s or {}).get("by_goal_type", {})
        out.append(f"| {label(name, s, goals)} | " + " | ".join(cell(by.get(g)) for g, _ in goals) + " |")
        if name in paper:
            out.append(_paper_row(name, paper[name], goals))
    out += [_paper_row(name, paper[name], goals) for name in reported]
    return "\n".join(out) + "\n"


def _paper_row(name: str, got: dict, goals, prefix: str = "paper: ") -> str:
    """A row of the paper's numbers in italics: `got` {goal: (SR, SPL)}, blank where it reports none."""
    return f"| *{prefix}{name}* | " + " | ".join("*{:.1f} / {:.1f}*".format(*got[g]) if g in got else ""
                                                  for g, _ in goals) + " |"


def difficulty_table(rows: list[tuple[str, dict | None]], goal: str = "point") -> str:
    """SR (n) per difficulty bin (geodesic / straight-line ratio), one row per agent that ran `goal`."""
    names = [b[2] for b in DIFFICULTY_BINS]
    out = [f"**{dict(GOALS)[goal]} SR by difficulty (geodesic / straight-line distance)**", "",
           "| method | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 1)]
    for name, s in rows:
        by = ((s or {}).get("by_goal_type", {}).get(goal) or {}).get("by_difficulty", {})
        if not any(v.get("n") for v in by.values()):
            continue                                    # this agent did not run this goal type
        out.append(f"| {label(name, s, ((goal, ''),))} | " + " | ".join(
            f"{100 * by[b]['sr']:.1f} (n={by[b]['n']})" if by.get(b, {}).get("n") else "-" for b in names) + " |")
    return "\n".join(out) + "\n"


def failure_table(rows: list[tuple[str, dict | None]], goal: str = "point") -> str:
    """Episodes by outcome (success, each failure cause) and mean collisions, one row per agent."""
    out = [f"**{dict(GOALS)[goal]} outcomes**", "", "| method | n | success | collisions (>15) | steps (500) | "
           "other | mean collisions |", "|---|---|---|---|---|---|---|"]
    for name, s in rows:
        t = (s or {}).get("by_goal_type", {}).get(goal)
        if not t or not t.get("n"):
            continue
        f = dict(t["failures"])
        c, st = f.pop("collisions", 0), f.pop("steps", 0)
        other = ", ".join(f"{k} {v}" for k, v in f.items()) or "0"
        out.append(f"| {label(name, s, ((goal, ''),))} | {t['n']} | {round(t['sr'] * t['n'])} | {c} | {st} | "
                   f"{other} | {t['collisions_mean']:.2f} |")
    return "\n".join(out) + "\n"


def category_table(rows: list[tuple[str, dict | None]], goals=(("object", "ObjectNav"), ("image", "ImageNav"))) -> str:
    """SR / SPL of object and image goals split by seen and unseen categories (never goals in training); one row
    per agent that ran object or image goals."""
    out = ["**By goal category: seen in training / unseen**", "",
           "| method | " + " | ".join(f"{g} seen | {g} unseen" for _, g in goals) + " |",
           "|" + "---|" * (2 * len(goals) + 1)]
    for name, s in rows:
        by = (s or {}).get("by_goal_type", {})
        cells = [cell((by.get(g) or {}).get("by_category", {}).get(k)) for g, _ in goals for k in ("seen", "unseen")]
        if all(c == "-" for c in cells):
            continue                                    # no object or image goals for this agent
        out.append(f"| {label(name, s)} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def paired_table(pairs: list[tuple[str, list[dict], str, list[dict]]], goal: str = "point",
                 heading: str | None = None) -> str:
    """Agent against agent on the same episodes: [(name a, records a, name b, records b)] -> Markdown.

    One row per pair: the shared episodes, each one's SR on them, the episodes only one solved and the McNemar
    p-value (`metrics.paired`); p above 0.05 means the gap is within the noise of that many episodes.
    """
    out = [f"**{heading or dict(GOALS)[goal] + ', on the same episodes'}**", "",
           "| a | b | n | SR a | SR b | only a | only b | p (McNemar) |", "|---|---|---|---|---|---|---|---|"]
    for na, ra, nb, rb in pairs:
        t = paired([r for r in ra if r["goal_type"] == goal], [r for r in rb if r["goal_type"] == goal])
        if t["n"]:
            out.append(f"| {na} | {nb} | {t['n']} | {100 * t['sr_a']:.1f} | {100 * t['sr_b']:.1f} | {t['only_a']} | "
                       f"{t['only_b']} | {p_text(t['p'])} |")
    return "\n".join(out) + "\n"


def learned_names(agents) -> list[str]:
    """The sorted variant names among evaluation agent labels: no classical agents, NAME-no-refiner as NAME."""
    base = {a for a, _ in BASELINE_ROWS + SEARCH_ROWS}
    return sorted({a[:-len(NO_REFINER)] if a.endswith(NO_REFINER) else a for a in agents} - base)


def paper_tables(rows: dict, names: list[str] | None = None, eval_dir=None) -> dict[str, str]:
    """Every table of results.md, as {key: Markdown string} in the order results.md shows them.

    Keys: "table2", "table3", "table4", "table5", "table7", "tried" (only when more than ThreeDiff ran), "views",
    "difficulty", "outcomes", "categories", then (with `eval_dir`) "paired_point", "paired_image",
    "paired_object" (each only where ThreeDiff and another agent ran that goal type): the comparisons
    against ThreeDiff on the same episodes. `reproduce` writes them all in order; notebooks 10 and 10b show
    the paper's tables with `reproduced_paper_table` and the kit's row labels (KIT_ROW_LABELS).

    rows: {agent label: {"by_goal_type": {goal: summary}, "labels": ...}}, e.g. `rows_from_folder(eval_dir)`;
        labels are classical agents (BASELINE_ROWS), variant names (`variants.VARIANTS`, `EXTRA_ROWS`) and
        NAME-no-refiner.
    names: the learned variants to show, in this order (default `learned_names(rows)`); a name without
        a row gives "-" cells.
    eval_dir: a folder of eval/<goal>/<agent>/ records for the paired tables (`paired_tables`); None: none.
    """
    names = learned_names(rows) if names is None else list(names)
    named = [(t, rows.get(a)) for a, t in BASELINE_ROWS]
    learned = {title(n): rows.get(n) for n in names}
    # Table 7's "w/o refiner" is ThreeDiff's; other variants' w/o refiner rows only where they were run
    no_ref = [("w/o refiner" if n == "threediff" else f"{title(n)} w/o refiner", rows.get(n + NO_REFINER))
              for n in names if n == "threediff" or rows.get(n + NO_REFINER)]
    table7 = no_ref + [("ThreeDiff", learned.get("ThreeDiff"))]
    searched = [(t, rows.get(a)) for a, t in SEARCH_ROWS]
    refined = [(title(n), rows[n]) for n in (JOINT, FRAME) if rows.get(n)]
    if refined and not rows.get("threediff" + NO_REFINER):
        # the second recipe's ThreeDiff has no refiner: Table 7 is it against itself + the joint stage (§5.3)
        # and + the paper's refiner trained behind it, frozen (reproduce's refiner stage)
        no_ref = [(n, s) for n, s in no_ref if n != "w/o refiner"]
        table7 = [("w/o refiner", learned.get("ThreeDiff")), *refined]
    parts = {"table2": results_table("table2", [(n, learned.get(n)) for n in ("ThreeDiff w/o F", "ThreeDiff")]),
             "table3": results_table("table3", [(n, learned.get(n)) for n in
                                                ("Point-only", "Image-only", "Object-only", "ThreeDiff")]),
             "table4": results_table("table4", named + [("ThreeDiff", learned.get("ThreeDiff"))],
                                     goals=(("point", "PointNav"),)),
             "table5": results_table("table5", searched[:1] + [(dict(BASELINE_ROWS)["astar-plan-depth-trust"],
                                                                rows.get("astar-plan-depth-trust"))]
                                     + [(n, learned.get(n)) for n in T5_LEARNED] + searched[1:],
                                     goals=T5_GOALS, reported=("ZSON", "NoMaD (pretrain)", "NoMaD (finetune)")),
             "table7": results_table("table7", table7)}
    tried = [(n, learned.get(n)) for n in ("ThreeDiff", *EXTRA_ROWS.values()) if learned.get(n)]
    if len(tried) > 1:
        parts["tried"] = results_table("tried", tried, goals=(("point", "PointNav"),))
    parts["views"] = results_table("views", [(n, learned.get(n)) for n in
                                             ("ThreeDiff", "ThreeDiff, global plan view",
                                              "ThreeDiff, egocentric plan view", "ThreeDiff w/o F")])
    every = [(k, v) for k, v in named + searched + list(learned.items()) + no_ref if v]
    parts.update(difficulty=difficulty_table(every), outcomes=failure_table(every), categories=category_table(every))
    if eval_dir is not None:
        titles = {**dict(BASELINE_ROWS + SEARCH_ROWS), **{n: title(n) for n in names},
                  "threediff" + NO_REFINER: "w/o refiner"}
        parts.update(paired_tables(eval_dir, titles))
    return parts


def paired_tables(eval_dir, titles: dict) -> dict[str, str]:
    """Every agent against ThreeDiff on the episodes both ran, per goal type (`paired_table`), from the
    records under eval_dir/<goal>/<agent>/; titles: {agent label: row name} (default the label).
    Returns {"paired_<goal>": Markdown} for the goal types where ThreeDiff and another agent ran."""
    from .runner import folder_records

    eval_dir, out = Path(eval_dir), {}
    for goal, _ in GOALS:
        ref = folder_records(eval_dir / goal / "threediff")
        others = sorted(p.name for p in (eval_dir / goal).glob("*") if p.is_dir() and p.name != "threediff")
        pairs = [(titles.get(a, a), folder_records(eval_dir / goal / a), "ThreeDiff", ref) for a in others]
        if ref and pairs:
            out[f"paired_{goal}"] = paired_table(pairs, goal=goal)
    return out


SWEEP_LABELS = {"zero": ("unperturbed", ""), "pose_xy": ("pose noise", " m"), "pose_yaw": ("yaw noise", "°"),
                "plan_shift": ("plan shifted", " m"), "plan_rotate": ("plan rotated", "°"),
                "plan_scale": ("plan scaled", "x"), "plan_preset": ("plan preset", "")}


def row_title(agent: str) -> str:
    """The table row of an evaluation's agent folder: a classical agent's (BASELINE_ROWS) or a variant's."""
    return dict(BASELINE_ROWS).get(agent) or title(agent)


def sweep_tables(folder, titles: dict | None = None,
                 reference=("astar-plan-depth", "astar-plan-depth-trust")) -> dict[str, str]:
    """The robustness sweeps of FOLDER/<agent>/<sweep>/<value>/ as two Markdown tables:
    "sweeps": PointNav SR (n) of every agent at every point (one row per perturbation, the unperturbed run
    first, then the sweeps in `sweeps.SWEEPS` order); "sweeps_paired": every learned agent (not one of
    BASELINE_ROWS) against each classical agent of `reference` that ran (A* on plan + depth and A* trusting
    depth, the strongest mapping agents) on the same episodes at each point (`paired_table`).
    titles: {agent folder: column name} (default `row_title`). {} when FOLDER holds no sweep."""
    from .sweeps import SWEEPS, point_records

    folder = Path(folder)
    agents = sorted(p.name for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []
    titles = titles or {a: row_title(a) for a in agents}
    got = {a: point_records(folder / a) for a in agents}
    order = ["zero", *SWEEPS]
    points = sorted({k for g in got.values() for k in g},
                    key=lambda k: (order.index(k[0]) if k[0] in order else len(order), k[0], k[1]))
    if not points:
        return {}

    def name(point):
        what, unit = SWEEP_LABELS.get(point[0], (point[0], ""))
        return what if point[0] == "zero" else f"{what} {point[1]:g}{unit}"

    head = "| perturbation | " + " | ".join(titles.get(a, a) for a in agents) + " |"
    out = ["**Robustness: PointNav SR (n) with one thing made wrong, the same episodes at every point**", "",
           head, "|" + "---|" * (len(agents) + 1)]
    for point in points:
        cells = [f"{100 * sum(r['success'] for r in got[a][point]) / len(got[a][point]):.1f} "
                 f"(n={len(got[a][point])})" if point in got[a] else "-" for a in agents]
        out.append(f"| {name(point)} | " + " | ".join(cells) + " |")
    refs = [r for r in ((reference,) if isinstance(reference, str) else reference) if got.get(r)]
    pairs = [(f"{titles.get(a, a)}, {name(p)}", got[a][p], titles.get(r, r), got[r][p])
             for p in points for r in refs for a in agents
             if a not in dict(BASELINE_ROWS) and p in got[a] and p in got[r]]
    tables = {"sweeps": "\n".join(out) + "\n"}
    if pairs:
        against = " and ".join(titles.get(r, r) for r in refs)
        tables["sweeps_paired"] = paired_table(
            pairs, heading=f"Robustness, against {against} on the same episodes at each point")
    return tables


# The paper's tables as notebooks 10 and 10b show them: every row says whose method or number it is.
KIT_ROW_LABELS = {
    "straight": "Straight line to the goal (kit baseline)",
    "astar-plan": "A* on the floor plan (kit baseline)",
    "astar-plan-depth": "A* on plan + depth (kit baseline)",
    "astar-oracle": "A* oracle, kit upper bound",
    "threediff": "ThreeDiff, mean of 30 (paper)",
    "threediff-seen": "ThreeDiff + seen check (kit)",
    "threediff_wo_f": "ThreeDiff w/o F, mean of 30 (paper)",
    "threediff_wo_f-seen": "ThreeDiff w/o F + seen check (kit)",
    "point_only": "Point-only, mean of 30 (paper)",
    "image_only": "Image-only, mean of 30 (paper)",
    "object_only": "Object-only, mean of 30 (paper)",
    "threediff_joint_refiner": "ThreeDiff + refiner, joint stage §5.3 (paper)",
    "threediff_frame_refiner": "ThreeDiff + the paper's refiner trained behind the frozen planner, mean of 30 (paper's "
                               "refiner, kit's recipe)",
    "threediff_global": "ThreeDiff, global plan view (paper's view)",
    "threediff_egocentric": "ThreeDiff, egocentric plan view (paper's view)",
    "explorer": "Explorer on plan + depth: rooms, then frontiers; ORB matching for images (kit baseline)",
    "astar-plan-depth-trust": "A* trusting depth over the plan; for objects and images the explorer's search (kit "
                              "baseline)",
    "astar-oracle-goal": "A* oracle told the goal's nearest success position, kit upper bound",
}
# The paper's table number: (title, the kit's rows as (agent folder, label or None for KIT_ROW_LABELS), columns,
# the paper's reported rows as (its row name, key of PAPER, row of PAPER[key]).
PAPER_TABLE_LAYOUT = {
    2: ("Table 2: the floor plan", (("threediff_wo_f", None), ("threediff", None), ("threediff-seen", None)), GOALS,
        (("ThreeDiff w/o F", "table2", "ThreeDiff w/o F"), ("ThreeDiff", "table2", "ThreeDiff"))),
    3: ("Table 3: single-modality training against joint masking",
        (("point_only", None), ("image_only", None), ("object_only", None), ("threediff", None)), GOALS,
        tuple((n, "table3", n) for n in ("Point-only", "Image-only", "Object-only", "ThreeDiff"))),
    4: ("Table 4: PointNav baselines",
        (("straight", None), ("astar-plan", None), ("astar-plan-depth", None),
         ("astar-plan-depth-trust", "A* trusting depth over the plan (kit baseline)"),
         ("astar-oracle", None),
         ("threediff", None), ("threediff-seen", None)), (("point", "PointNav"),),
        tuple((n, "table4", n) for n in ("DD-PPO", "FloDiff (pretrain)", "FloDiff (finetune)", "ThreeDiff"))),
    5: ("Table 5: ImageNav and ObjectNav baselines",
        (("explorer", None), ("astar-plan-depth-trust", None),
         ("threediff_wo_f", "ThreeDiff w/o F, mean of 30: the kit's NoMaD stand-in (paper's ablation)"),
         ("threediff", None), ("threediff-seen", None), ("astar-oracle-goal", None)), T5_GOALS,
        tuple((n, "table5", n) for n in ("ZSON", "NoMaD (pretrain)", "NoMaD (finetune)", "ThreeDiff"))),
    7: ("Table 7: the refiner", (("threediff", "ThreeDiff, no refiner, mean of 30 (paper)"),
                                 ("threediff_joint_refiner", None), ("threediff_frame_refiner", None)), GOALS,
        (("w/o refiner", "table7", "w/o refiner"), ("ThreeDiff", "table7", "ThreeDiff"))),
}


def reproduced_paper_table(number: int, eval_dir) -> str:
    """The paper's Table `number` (2, 3, 4, 5 or 7; 6 is `sequence_table`) as the kit reproduces it, as Markdown.

    The kit's rows are read from eval_dir/<goal>/<agent>/summary.json ("SR [95% interval] / SPL (n)", percent;
    "-" where the agent did not run that goal type), labelled by KIT_ROW_LABELS; the paper's reported HM3D
    rows (PAPER) follow in italics, marked "reported". The kit's SPL takes l into the success region, the
    paper's the geodesic to the goal, so the kit's SPL of one path is the lower of the two.
    """
    heading, kit_rows, goals, paper_rows = PAPER_TABLE_LAYOUT[number]
    out = [f"**{heading} (the paper's numbering)**", "",
           "| method | " + " | ".join(f"{g} SR [95%] / SPL" for _, g in goals) + " |", "|" + "---|" * (len(goals) + 1)]
    measured = rows_from_folder(eval_dir)
    for agent, name in kit_rows:
        s = measured.get(agent)
        by = (s or {}).get("by_goal_type", {})
        out.append(f"| {label(name or KIT_ROW_LABELS.get(agent, agent), s, goals)} | "
                   + " | ".join(cell(by.get(g)) for g, _ in goals) + " |")
    for name, key, row in paper_rows:
        got = PAPER[key][row]
        out.append(f"| *{name}, reported (paper, HM3D)* | " + " | ".join(
            "*{:.1f} / {:.1f}*".format(*got[g]) if g in got else "" for g, _ in goals) + " |")
    return "\n".join(out) + "\n"


def paired_in_folder(eval_dir, goal: str, a: str, b: str) -> dict:
    """`metrics.paired` of agents a and b (folders under eval_dir/<goal>/) on the episodes both ran."""
    from .runner import folder_records

    return paired(folder_records(Path(eval_dir) / goal / a), folder_records(Path(eval_dir) / goal / b))


def p_text(p: float) -> str:
    """A p-value as the kit's pages print it: 'p < 0.001', 'p = 0.005' (three places below 0.01), 'p = 0.19'."""
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}" if p < 0.01 else f"p = {p:.2f}"


def paired_phrase(t: dict) -> str:
    """One reading of a `metrics.paired` result: 'SR a against SR b on the N episodes both ran (...)'."""
    p = p_text(t["p"])
    return (f"{100 * t['sr_a']:.1f} against {100 * t['sr_b']:.1f} on the {t['n']} episodes both ran "
            f"({t['only_a']} solved only by the first, {t['only_b']} only by the second; McNemar {p})")


def failure_causes_table(eval_dir, agents, goals=("point", "object", "image")) -> str:
    """How episodes end, from the records: per agent folder and goal type, episodes, failures, failures at the
    16th collision, failures out of steps, mean collisions per episode (Markdown)."""
    from .runner import folder_records

    out = ["| row | goal | n | failures | at the 16th collision | out of steps | collisions per episode |",
           "|---|---|---|---|---|---|---|"]
    for agent in agents:
        for goal in goals:
            recs = folder_records(Path(eval_dir) / goal / agent)
            if not recs:
                continue
            fails = [r for r in recs if not r["success"]]
            out.append(f"| {KIT_ROW_LABELS.get(agent, agent)} | {goal} | {len(recs)} | {len(fails)} | "
                       f"{sum(r['failure'] == 'collisions' for r in fails)} | "
                       f"{sum(r['failure'] == 'steps' for r in fails)} | "
                       f"{sum(r['collisions'] for r in recs) / len(recs):.2f} |")
    return "\n".join(out) + "\n"


def spl_spread_table(eval_dir, agents, goal: str = "point") -> str:
    """How SPL spreads over each agent's successes (median, minimum, maximum, share at 0.995 or more), Markdown."""
    import numpy as np

    from .runner import folder_records

    out = [f"| row ({dict(GOALS)[goal]}) | successes | SPL median | min | max | share >= 0.995 |",
           "|---|---|---|---|---|---|"]
    for agent in agents:
        v = np.array([r["spl"] for r in folder_records(Path(eval_dir) / goal / agent) if r["success"]])
        if v.size:
            out.append(f"| {KIT_ROW_LABELS.get(agent, agent)} | {v.size} | {np.median(v):.3f} | {v.min():.3f} | "
                       f"{v.max():.3f} | {100 * np.mean(v >= 0.995):.0f}% |")
    return "\n".join(out) + "\n"


def two_folders_table(dir_a, dir_b, name_a: str, name_b: str, agents, goals=("point", "object", "image")) -> str:
    """The same agents evaluated twice (two evaluation folders, e.g. the full run's fp32 weights and the
    bundled fp16 file), paired on the episodes both ran: SR of each, the episodes only one solved, McNemar p."""
    out = [f"| row | goal | n | SR, {name_a} | SR, {name_b} | only {name_a} | only {name_b} | p (McNemar) |",
           "|---|---|---|---|---|---|---|---|"]
    from .runner import folder_records

    for agent in agents:
        for goal in goals:
            t = paired(folder_records(Path(dir_a) / goal / agent), folder_records(Path(dir_b) / goal / agent))
            if t["n"]:
                out.append(f"| {KIT_ROW_LABELS.get(agent, agent)} | {goal} | {t['n']} | {100 * t['sr_a']:.1f} | "
                           f"{100 * t['sr_b']:.1f} | {t['only_a']} | {t['only_b']} | {p_text(t['p'])} |")
    return "\n".join(out) + "\n"


# Table 6 (GOAT-Bench's setting): the sequence runs of FOLDER/<agent>/, as KIT_ROW_LABELS names them
SEQUENCE_ROWS = ("explorer", "astar-plan-depth-trust", "threediff_wo_f", "threediff", "threediff-seen")
SEQUENCE_GOALS = (*T5_GOALS, ("point", "PointNav"))


def sequence_table(folder) -> str:
    """The paper's Table 6 as the kit reproduces it: per agent of FOLDER/<agent>/ (runs of `evaluate
    --sequence K`), SR / SPL over the goals of each type (ImageNav and ObjectNav as the paper's columns, then
    PointNav, the kit's), and the sequences whose every goal was reached; the paper's GOAT-Bench rows
    follow in italics. "" when FOLDER holds no sequence run."""
    from .runner import folder_records
    from .sequences import sequence_summary

    folder = Path(folder)
    got = {a: folder_records(folder / a) for a in SEQUENCE_ROWS if (folder / a).is_dir()}
    got = {a: rs for a, rs in got.items() if rs}
    if not got:
        return ""
    out = ["**Table 6: sequences of goals, GOAT-Bench's setting (the paper's numbering)**", "",
           "| method | " + " | ".join(f"{g} SR [95%] / SPL" for _, g in SEQUENCE_GOALS) + " | every goal reached |",
           "|" + "---|" * (len(SEQUENCE_GOALS) + 2)]
    for a, rs in got.items():
        by = summarize_by(rs)
        seq = sequence_summary(rs)["sequences"]
        k = {r["goals"] for r in rs}
        out.append(f"| {label(KIT_ROW_LABELS.get(a, a), load_summary(folder / a))} | "
                   + " | ".join(cell(by.get(g)) for g, _ in SEQUENCE_GOALS)
                   + f" | {100 * seq['all_reached']:.1f} % of {seq['n']} ({'/'.join(map(str, sorted(k)))} goals) |")
    out += [_paper_row(f"{n}, reported (GOAT-Bench val seen)", PAPER["table6"][n], SEQUENCE_GOALS, "") + " |"
            for n in PAPER["table6"]]
    return "\n".join(out) + "\n"


def sequence_paired(folder, goals=SEQUENCE_GOALS) -> str:
    """Every agent of FOLDER/<agent>/ against ThreeDiff (mean of 30) on the same goals of the same sequences,
    per goal type (`paired_table`); "" without ThreeDiff's run."""
    from .runner import folder_records

    folder = Path(folder)
    ref = folder_records(folder / "threediff")
    if not ref:
        return ""
    pairs = [(KIT_ROW_LABELS.get(a, a), folder_records(folder / a), "ThreeDiff", ref)
             for a in SEQUENCE_ROWS if a != "threediff" and (folder / a).is_dir()]
    return "\n".join(paired_table(pairs, goal=g, heading=f"Table 6, {name}: against ThreeDiff on the same goals")
                     for g, name in goals)
