"""The closed-loop development set: a variant and the baseline planner on the same development episodes.

Choices about the learned planner are measured here, in closed loop, and never on the 40 evaluation
apartments (seeds 50000-50039, touched only for the full run's evaluation, docs/results.md). The development
apartments are procedural apartments with their own seeds (DEV_SEED = 70000 onwards, varied appearance); `develop_scenes`
generates the missing ones and `check_not_evaluation` refuses a folder that holds an evaluation apartment.

`run_development` evaluates two checkpoints (the variant and the baseline, by default the bundled ThreeDiff)
per goal type with one `runner.EvalConfig`, so both run the same episodes; the baseline's records are cached
in a folder named by the baseline and a digest of the config and the scene folder, so they are made once
and reused by every variant. `development_report` is the Markdown of the comparison, made of the kit's own
tables (`tables.results_table`, `failure_table`, `paired_table`). `recipe_row` and `recipe_table` gather
many runs into the table of what was tried (docs/threediff.md and notebook 07); `TRIED` lists the bundled runs
(data_samples/results/development/) in the order they were tried.
"""
from __future__ import annotations

import hashlib
import json
import re
from dataclasses import replace
from pathlib import Path

from ..data.collect import find_scenes
from ..errors import FloverseError
from ..provenance import run_name
from .learned import learned_factory
from .metrics import paired, summarize
from .runner import EvalConfig, evaluate, folder_records
from .tables import GOALS, failure_table, p_text, paired_table, results_table

DEV_SEED = 70000                       # the first development apartment
EVAL_SEEDS = range(50000, 50040)       # the evaluation apartments: never used for development
_EVAL_NAME = re.compile(r"apartment_500[0-3]\d(\D|$)")

# The bundled development runs (data_samples/results/development/<folder>/), in the order they were tried:
# (folder, what changed, the row it is compared with or None).
TRIED = [
    ("first_recipe", "the first recipe's planner (RGB-D history of 2 frames at 48 px, U-Net 16/32/64 x 1, "
     "route view, 1,500 x 64 steps, refiner)", None),
    ("first_recipe_8", "the same, mean of 8 samples instead of 30", "first_recipe"),
    ("depth_path", "depth-only tokens of one 64 px frame, the walked path (8 x 10 cm), U-Net 32/64/128 x 2, "
     "route 2 m ahead, 2,500 x 128 steps, point goals, no refiner", "first_recipe"),
    ("depth_path_8", "the same, mean of 8 samples", "depth_path"),
    ("depth_path_rgb", "RGB + depth tokens instead of depth only", "depth_path"),
    ("depth_path_frames", "the history as 2 frames 0.8 m apart instead of the walked path", "depth_path"),
    ("depth_path_dagger", "+ DAgger round 1 (its own states in 486 train episodes, 3,074 labelled; "
     "`--dagger-path none`)", "depth_path"),
    ("depth_path_dagger_walked", "the same DAgger round, each state with its own walked path (`--dagger-path walked`)",
     "depth_path_dagger"),
    ("depth_path_dagger_safest", "the same planner, the safest of 30 samples instead of their mean",
     "depth_path_dagger"),
    ("all_goals", "depth_path for point, object and image goals, plan view ego_route", "depth_path"),
    ("threediff_round1", "+ DAgger round 1 (`--dagger-path none`): the round-1 planner", "all_goals"),
    ("threediff_round1_wo_f", "the same without a floor plan (w/o F)", "threediff_round1"),
    ("threediff_round1_joint_refiner", "the round-1 planner + 300 joint steps with a refiner (§5.3)",
     "threediff_round1"),
    ("threediff", "+ DAgger round 2 (the round-1 planner's states), each DAgger state with its walked path: "
     "the first full run's ThreeDiff (no rooms channel)", "threediff_round1"),
    ("threediff_wo_f", "the same without a floor plan (w/o F)", "threediff"),
    ("threediff_refiner", "that ThreeDiff + the stand-in refiner of `checkpoints/refiner.pt`", "threediff"),
    ("threediff_seen", "that ThreeDiff, aggregation `seen` instead of the mean (the kit's, not the paper's)",
     "threediff"),
    ("threediff_round3", "+ DAgger round 3 (that ThreeDiff's states), mean of 30", "threediff"),
    ("threediff_6", "that ThreeDiff as a fp16 file (`models.checkpoint.strip`), 6 episodes per apartment and goal "
     "type instead of 2", "threediff"),
    ("threediff_visited", "the same recipe from scratch, the plan crop with a second channel: the plan within 1 m "
     "of the path walked so far (`--set plan_visited=true`, the round-1 and last planners; trained with 2 threads), "
     "6 episodes per apartment", "threediff_6"),
    ("threediff_6_seen", "threediff_6 with aggregation `seen` instead of the mean (the kit's, not the paper's)",
     "threediff_6"),
    ("threediff_visited_seen", "threediff_visited with aggregation `seen` (the kit's)", "threediff_6_seen"),
    ("rooms_control", "the recipe's last planner from scratch on threediff_visited's data (the expert's and its two "
     "DAgger rounds; no visited channel; trained with 1 thread beside threediff_rooms), 6 episodes per apartment",
     "threediff_6"),
    ("threediff_rooms", "rooms_control with the kit's rooms channel: each typed room of the plan crop shaded by how "
     "often the goal's category is found in a room of its type in the training apartments (`--set plan_rooms=true`; "
     "object goals only)", "rooms_control"),
    ("rooms_control_seen", "rooms_control with aggregation `seen` (the kit's)", "threediff_6_seen"),
    ("threediff_rooms_seen", "threediff_rooms with aggregation `seen` (the kit's)", "rooms_control_seen"),
    ("rooms_control_s1", "rooms_control with training seed 1 instead of 0 (the weights, the sample order, the "
     "noise)", "rooms_control"),
    ("threediff_rooms_s1", "threediff_rooms with training seed 1", "rooms_control_s1"),
    ("threediff_rooms_zeroed", "threediff_rooms with its room prior emptied, so that its rooms channel reads zeros "
     "(object goals)", "threediff_rooms"),
    ("threediff_rooms_s1_zeroed", "threediff_rooms_s1 with its room prior emptied (object goals)",
     "threediff_rooms_s1"),
    ("rooms_control_s2", "rooms_control with training seed 2", "rooms_control"),
    ("threediff_rooms_s2", "threediff_rooms with training seed 2", "rooms_control_s2"),
    ("rooms_control_s1_seen", "rooms_control_s1 with aggregation `seen` (the kit's; object goals)",
     "rooms_control_seen"),
    ("threediff_rooms_s1_seen", "threediff_rooms_s1 with aggregation `seen` (the kit's; object goals)",
     "rooms_control_s1_seen"),
    ("rooms_control_s2_seen", "rooms_control_s2 with aggregation `seen` (the kit's; object goals)",
     "rooms_control_seen"),
    ("threediff_rooms_s2_seen", "threediff_rooms_s2 with aggregation `seen` (the kit's; object goals)",
     "rooms_control_s2_seen"),
    ("depth_path_dagger_walked_look1", "route sub-goal 1 m ahead instead of 2 m", "depth_path_dagger_walked"),
    ("depth_path_dagger_walked_look3", "route sub-goal 3 m ahead instead of 2 m", "depth_path_dagger_walked"),
    ("depth_path_dagger_walked_wide", "U-Net 64/128/256 instead of 32/64/128", "depth_path_dagger_walked"),
    ("image_rooms_control", "the full run's ThreeDiff (`reproduce --plan-rooms`: the rooms channel through the whole "
     "DAgger chain), the control of the image-rooms study", "threediff_6"),
    ("threediff_image_rooms", "image_rooms_control with image goals' rooms shaded too, by the room type a small CNN "
     "tells from the goal view (`--set image_rooms=true`), trained on the same data with the same seed",
     "image_rooms_control"),
    ("image_rooms_control_seen", "image_rooms_control with aggregation `seen` (the kit's; image goals)",
     "image_rooms_control"),
    ("threediff_image_rooms_seen", "threediff_image_rooms with aggregation `seen` (the kit's; image goals)",
     "image_rooms_control_seen"),
    ("image_rooms_control_s1_seen", "image_rooms_control retrained with training seed 1, aggregation `seen` (image "
     "goals)", "image_rooms_control_seen"),
    ("threediff_image_rooms_s1_seen", "threediff_image_rooms with training seed 1, aggregation `seen` (image goals)",
     "image_rooms_control_s1_seen"),
    ("image_rooms_control_s2_seen", "image_rooms_control retrained with training seed 2, aggregation `seen` (image "
     "goals)", "image_rooms_control_seen"),
    ("threediff_image_rooms_s2_seen", "threediff_image_rooms with training seed 2, aggregation `seen` (image goals)",
     "image_rooms_control_s2_seen"),
]


def check_not_evaluation(scenes_dir) -> None:
    """Raise FloverseError when a scene of `scenes_dir` is an evaluation apartment.

    A scene is one when its scene.json says it was generated with a seed in EVAL_SEEDS (`meta.seed`), or
    when its folder is named apartment_50000 .. apartment_50039 (a copy or an imported scene that kept the name).
    """
    for sp in find_scenes(scenes_dir):
        meta = json.loads((sp / "scene.json").read_text()).get("meta") or {}
        seed = meta.get("seed") if "generate_apartment" in str(meta.get("generator", "")) else None
        if (seed is not None and int(seed) in EVAL_SEEDS) or _EVAL_NAME.match(sp.name):
            raise FloverseError(f"{sp} is an evaluation apartment (seeds {EVAL_SEEDS.start}-{EVAL_SEEDS.stop - 1}): "
                                f"develop on the development apartments (seeds {DEV_SEED}+), never on the "
                                "evaluation set; give another --dev-scenes")


def develop_scenes(folder, n: int = 20, seed: int = DEV_SEED, progress: bool = False) -> Path:
    """The development apartments seed .. seed + n - 1 (varied appearance) in `folder`; writes the missing ones.

    Returns the folder. A seed range that touches EVAL_SEEDS is refused.
    """
    from ..geometry.sceneio import save_scene
    from ..geometry.scenes import ApartmentConfig, generate_apartment

    if n < 1:
        raise ValueError(f"the development set needs at least one apartment, not {n}")
    if seed < EVAL_SEEDS.stop and seed + n > EVAL_SEEDS.start:
        raise FloverseError(f"seeds {seed}-{seed + n - 1} overlap the evaluation apartments "
                            f"({EVAL_SEEDS.start}-{EVAL_SEEDS.stop - 1})")
    out = Path(folder)
    cfg = ApartmentConfig(appearance="varied")
    for s in range(seed, seed + n):
        name = f"apartment_{s:04d}"                      # generate_apartment's name for one storey
        if not (out / name / "scene.json").is_file():
            save_scene(generate_apartment(s, cfg), out / name)
            if progress:
                print(f"wrote development apartment {out / name}")
    return out


def config_digest(eval_config: EvalConfig, scenes_dir) -> str:
    """8 hex digits naming (config, scene folder): the baseline cache of one development setting.

    The goal types are left out: each is evaluated alone (its own sub-folder), and its episodes do not
    depend on which other goal types a run asks for. At the paper's sampler (DDPM, all trained steps) the
    sampler fields are left out too, so the digest of such a setting is the one its caches were made with."""
    config = replace(eval_config, goal_types=("point",)).to_json()
    if (config["protocol"]["sampler"], config["protocol"]["denoise_steps"]) == ("ddpm", None):
        config["protocol"] = {k: v for k, v in config["protocol"].items() if k not in ("sampler", "denoise_steps")}
    key = json.dumps({"config": config,
                      "scenes": str(Path(scenes_dir).resolve())}, sort_keys=True)
    return hashlib.sha1(key.encode()).hexdigest()[:8]


def run_development(variant, baseline, scenes_dir, variant_dir, cache_dir, eval_config: EvalConfig,
                    variant_name: str = "variant", workers: int = 1, batch: int = 8,
                    progress: bool = True, overwrite: bool = False, device: str = "cpu") -> dict:
    """Evaluate checkpoints `variant` and `baseline` on the same episodes, one evaluation per goal type.

    eval_config: the episodes and protocol; its goal_types are run one at a time (each with episodes_per_scene
    episodes per scene). Records go to variant_dir/<goal>/ and cache_dir/<baseline name>_<digest>/<goal>/, reused
    when already complete (`evaluate` resumes); the baseline's name is its run's name (`provenance.run_name`: the
    file's stem, or its run folder's name for RUN/checkpoint.pt), so that two runs' checkpoints never share a cache.
    Every folder holds its run.json (`runner.evaluate`): a variant retrained in place is refused there, naming the
    change, unless `overwrite` clears the variant's folders first (the baseline's cache is never cleared: a
    changed baseline file is refused in its cache folder; delete that folder to remake it).
    device: where the planners run ("cpu", "cuda", "auto": `learned.learned_factory`; not in the records).
    Returns {"variant": (name, records), "baseline": (name, records),
    "summaries": {name: {"by_goal_type": ..., "labels": ...}}}.
    """
    check_not_evaluation(scenes_dir)
    base_name = run_name(baseline)
    base_dir = Path(cache_dir) / f"{base_name}_{config_digest(eval_config, scenes_dir)}"
    agents = ((variant_name, variant, Path(variant_dir)), (base_name, baseline, base_dir))
    if variant_name == base_name:
        raise ValueError(f"the variant and the baseline are both named {base_name!r}: give the variant another name")
    out = {"summaries": {}}
    for key, (name, ckpt, where) in zip(("variant", "baseline"), agents):
        factory = learned_factory(ckpt, label=name, device=device)
        fresh = overwrite and key == "variant"
        row = out["summaries"].setdefault(name, {"by_goal_type": {}, "labels": {}})
        records = []
        for goal in eval_config.goal_types:
            s = evaluate(factory, scenes_dir, where / goal, replace(eval_config, goal_types=(goal,)),
                         workers=workers, progress=progress, batch=batch, overwrite=fresh)
            row["by_goal_type"].update(s["by_goal_type"])
            row["labels"] = s["labels"]
            records += folder_records(where / goal)
        out[key] = (name, records)
    return out


def development_report(result: dict, title: str = "Development apartments") -> str:
    """Markdown per goal type: SR [95%] / SPL, outcomes by failure cause with collisions per episode, and the
    variant against the baseline on the same episodes (McNemar p), from `run_development`'s result."""
    (na, ra), (nb, rb) = result["variant"], result["baseline"]
    rows = [(na, result["summaries"][na]), (nb, result["summaries"][nb])]
    goals = [(g, t) for g, t in GOALS if any(g in s["by_goal_type"] for _, s in rows)]
    parts = [f"# {title}: {na} against {nb}", ""]
    for g, t in goals:
        parts += [f"## {t}", "", results_table(f"{t}: SR [95%] / SPL", rows, goals=((g, t),)),
                  failure_table(rows, g), paired_table([(na, ra, nb, rb)], goal=g)]
    return "\n".join(parts)


def recipe_row(folder) -> dict:
    """What one development run measured: {"records": [...], "train_minutes": float | None, "options": dict}.

    folder: a `develop` run (RUN/dev_eval/<goal>/ records, RUN/log.csv, RUN/develop_train.json) or a bundled
    copy of one (`data_samples/results/development/<name>/`, the same files). Minutes are the training log's
    last `seconds` (the planner stage and the joint stage, the sample preparation left out).
    """
    import csv

    folder = Path(folder)
    records = [r for g in sorted((folder / "dev_eval").glob("*")) for r in folder_records(g)]
    if not records:
        raise FloverseError(f"{folder} has no development records (dev_eval/<goal>/episodes.jsonl): run `develop`")
    minutes = None
    log = folder / "log.csv"
    if log.is_file():
        rows = list(csv.DictReader(log.open()))
        minutes = float(rows[-1]["seconds"]) / 60 if rows else None
    opts = folder / "develop_train.json"
    return {"records": records, "train_minutes": minutes,
            "options": json.loads(opts.read_text()) if opts.is_file() else {}}


def recipe_table(entries: list[tuple[str, str, dict, str | None]], goals=GOALS) -> str:
    """The recipe search as Markdown: one row per variant, measured in closed loop on the development episodes.

    entries: (name, what changed, `recipe_row(...)`, the name of the row it is compared with or None), in
    the order tried. Columns: training minutes; per goal type run, SR / SPL (percent) and n; for PointNav
    the mean collisions per episode and how many failures were the 16th collision; and the paired test
    against the compared row on the shared episodes of each goal type (episodes only this one solved /
    only the other, McNemar p).
    """
    present = [(g, t) for g, t in goals if any(r["goal_type"] == g for _, _, row, _ in entries for r in row["records"])]
    head = ["variant", "change", "train min"]
    for g, t in present:
        head += [f"{t} SR / SPL (n)"] + (["collisions / ep", "failures: collisions"] if g == "point" else [])
    head += ["vs", "only this / only that, p"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    by_name = {name: row for name, _, row, _ in entries}
    for name, change, row, against in entries:
        cells = [name, change, "-" if row["train_minutes"] is None else f"{row['train_minutes']:.0f}"]
        for g, _ in present:
            rs = [r for r in row["records"] if r["goal_type"] == g]
            s = summarize(rs)
            cells.append(f"{100 * s['sr']:.1f} / {100 * s['spl']:.1f} ({s['n']})" if s["n"] else "-")
            if g == "point":
                fails = [r for r in rs if not r["success"]]
                cells += [f"{s['collisions_mean']:.1f}" if s["n"] else "-",
                          f"{sum(r['failure'] == 'collisions' for r in fails)} of {len(fails)}" if s["n"] else "-"]
        tests = []
        if against is not None:
            if against not in by_name:
                raise ValueError(f"row {name!r} is compared with {against!r}, which is not a row of the table")
            for g, t in present:
                p = paired([r for r in row["records"] if r["goal_type"] == g],
                           [r for r in by_name[against]["records"] if r["goal_type"] == g])
                if p["n"]:
                    tests.append(f"{t} {p['only_a']}/{p['only_b']}, {p_text(p['p'])}")
        cells += [against or "-", "; ".join(tests) or "-"]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"
