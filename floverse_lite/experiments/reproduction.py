"""The whole pipeline of `reproduce` as one resumable graph of jobs (`jobs.Job`), built from typed settings.

`full_jobs(ReproduceConfig(...), DIR)` gives, in the order they are preferred when several are ready:

1. scenes:   DIR/scenes/train (varied apartments seeded 1000.., the bundled planner's) and DIR/scenes/eval
             (seeded 50000..: never trained on);
2. dataset:  `collect` on the train scenes into DIR/dataset (`episodes_per_scene` expert episodes per apartment);
3. chain:    the second recipe's DAgger chain (`variants.CHAIN`; docs/threediff.md): a point-only
             round-0 planner, DAgger round 1 on its states, the round-1 all-goal planner, DAgger round 2 on
             its states (each round in `workers` processes over disjoint train scenes);
4. variants: every planner variant (`variants.VARIANTS`) trained with the recipe on the expert's samples and
             both DAgger rounds, and ThreeDiff continued with `refiner_steps` joint planner + refiner steps
             (§5.3, the paper's Table 7);
   refiner:  the paper's refiner (§5.2) trained behind the frozen ThreeDiff on its own plans (a DAgger round
             of its states, then `train-refiner --planner`: the REFINER_* recipe of the bundled refiner), and
             ThreeDiff with it inside on ThreeDiff's episodes (`variants.FRAME`, the paper's Table 7);
5. evaluate: the classical agents on PointNav and every variant on its goal types in the eval scenes
             (ThreeDiff's rows, mean and seen check, at `episodes` per goal type, the others at
             `episodes_other`, on ThreeDiff's episodes; every learned row samples `samples` trajectories
             per inference, the paper's 30);
6. sweeps:   the robustness sweeps (SWEEP_VALUES) of the A* agents and ThreeDiff in the first SWEEP_SCENES
             eval apartments;
7. table5:   the paper's Table 5: the explorer, A* trusting depth and the A* oracle told the goal on object and
             image goals, on ThreeDiff's episodes;
8. table6:   the paper's Table 6: sequences of SEQUENCE_GOALS goals (`evaluation.sequences`),
             SEQUENCES_PER_SCENE per eval apartment, for ThreeDiff (mean and seen check), its w/o F, the
             explorer and A* trusting depth.

Every job after ThreeDiff's or its w/o F's training reads the planner as data_samples/ ships it (SHIPPED:
DIR/checkpoints/<name>/<name>.pt, fp16 EMA weights, written by `shipped` right before the first job that needs it):
the run's rows, sweeps, sequences and refiner stage are those of the bundled file itself.

Each job's command is made from a `commands.TrainRun` or `commands.EvalRun` (or the options of scenes,
collect, dagger) by `commands`, and runs in its own process. `quick_jobs(DIR)` is the evaluation part on
the bundled sample apartments and planners with few episodes: a smoke run, not a measurement.
"""
from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass, fields, replace
from pathlib import Path

from .. import validate
from .jobs import Job

TRAIN_SEED, EVAL_SEED = 1000, 50000
LEARNED_BATCH = 8      # learned agents' episodes in lock-step (evaluate --batch's default; the same records)
SEEN = "-seen"                         # label suffix: the variant's row with the seen check (`variants.ROWS`)
SWEEP_SCENES = 8                       # the sweeps run in the first 8 eval apartments, 5 PointNav episodes each
SWEEP_VALUES = {"classical": {"pose_xy": (0.1, 0.25, 0.5), "plan_shift": (0.25, 0.5, 1.0),
                              "plan_rotate": (2.0, 5.0, 10.0)},
                "learned": {"pose_xy": (0.25, 0.5), "plan_shift": (0.5, 1.0), "plan_rotate": (5.0, 10.0)}}
DAGGER_EPISODES = 3                    # expert episodes per train apartment each DAgger round runs
SEQUENCES_PER_SCENE = 2                # Table 6: sequences per eval apartment, of SEQUENCE_GOALS goals each
TABLE5_AGENTS = ("explorer", "astar-plan-depth-trust", "astar-oracle-goal")   # Table 5's classical rows
TABLE6_AGENTS = ("threediff", "threediff" + SEEN, "threediff_wo_f", "explorer", "astar-plan-depth-trust")
# the paper's refiner (§5.2) behind the frozen ThreeDiff, the recipe of data_samples/checkpoints/threediff_refiner.pt
# (`train.own_plans`): a DAgger round of ThreeDiff's own states (REFINER_PER_EPISODE labelled per episode, half of
# them right after a collision), then a REFINER_SCHEDULE-step schedule on the plans ThreeDiff draws at the expert's
# states and those of DAgger rounds 1 to REFINER_ROUND, whose REFINER_SNAPSHOT-step snapshot is the refiner (the step
# of the highest mean SR on the development apartments, measured once for the bundled refiner)
REFINER_ROUND, REFINER_PER_EPISODE = 3, 12
REFINER_SCHEDULE, REFINER_SNAPSHOT, REFINER_SNAPSHOT_EVERY = 6000, 4500, 1500
# the planners data_samples/ ships: every job after their training reads ck/<name>/<name>.pt, the file as bundled
# (`shipped`: fp16 weights, `models.checkpoint.strip`), so that the run's rows are those of the bundled file
SHIPPED = ("threediff", "threediff_wo_f")


@dataclass(frozen=True)
class ReproduceConfig:
    """The size of a full run (the defaults are the bundled full run's, data_samples/results/full)."""

    train_scenes: int = 200            # apartments to train on
    episodes_per_scene: int = 6        # expert episodes per training apartment
    eval_scenes: int = 40              # unseen apartments to evaluate in
    episodes: int = 200                # ThreeDiff's episodes per goal type
    episodes_other: int = 100          # episodes per goal type of every other row
    train_steps: int = 2500            # planner steps per training run
    refiner_steps: int = 300           # joint planner + refiner steps (§5.3, the paper's Table 7)
    samples: int = 30                  # trajectories sampled per inference by the learned rows and the DAgger
                                       # rounds: the paper's 30 (the kit's default elsewhere is 16)
    workers: int = 2                   # jobs at a time, one core each
    device: str = "auto"               # where the training, DAgger and learned evaluation jobs run their networks
                                       # (`models.device`: auto, cpu, cuda); the records do not depend on it
    plan_rooms: bool = False           # the kit's rooms channel (`PlannerConfig.plan_rooms`) on every planner
                                       # that reads the egocentric plan crop, the DAgger chain's round 1 included

    def __post_init__(self):
        if not isinstance(self.plan_rooms, bool):
            raise ValueError(f"ReproduceConfig.plan_rooms must be True or False, got {self.plan_rooms!r}")
        bad = [f"{f.name}={getattr(self, f.name)!r}" for f in fields(self) if f.name not in ("device", "plan_rooms")
               and (not isinstance(getattr(self, f.name), int) or getattr(self, f.name) < 1)]
        if bad:
            raise ValueError(f"ReproduceConfig needs whole numbers >= 1; got {', '.join(bad)}")
        validate.check_choice("ReproduceConfig.device", self.device, ("auto", "cpu", "cuda"))


def full_jobs(rc: ReproduceConfig, out) -> list[Job]:
    """Every job of the full run into folder `out`, in the order they are preferred when several are ready."""
    from ..evaluation.variants import JOINT, VARIANTS
    from .commands import command_argv

    out = Path(out)
    sc, ds, ck = out / "scenes", out / "dataset", out / "checkpoints"
    jobs = [Job("scenes/train", command_argv("scenes", n=rc.train_scenes, seed=TRAIN_SEED, out=sc / "train",
                                            appearance="varied"), "scenes"),
            Job("scenes/eval", command_argv("scenes", n=rc.eval_scenes, seed=EVAL_SEED, out=sc / "eval",
                                           appearance="varied"), "scenes"),
            Job("dataset", command_argv("collect", scenes=sc / "train", out=ds,
                                        episodes_per_scene=rc.episodes_per_scene, workers=rc.workers), "dataset",
                after=("scenes/train",), cores=rc.workers)]
    jobs += _chain_jobs(rc, sc, ds, ck)
    rounds2 = tuple(f"dagger/2/{i}" for i in range(max(1, rc.workers)))
    jobs += [_train_job(v, rc, ds, ck, rounds2, dagger=2) for v in VARIANTS.values()]
    # the paper's Table 7: ThreeDiff's finished planner continued with the joint stage (train resumes a copy of its run)
    joint = replace(VARIANTS["threediff"], name=JOINT)
    jobs.append(replace(_train_job(joint, rc, ds, ck, ("train/threediff",), dagger=2, refiner_steps=rc.refiner_steps),
                        before=lambda: _copy_run(ck / "threediff", ck / JOINT)))
    jobs += _evaluations(rc, sc / "eval", ck, out)
    jobs += _sweep_jobs(ck / "threediff" / "checkpoint.pt", _subset(sc / "eval", sc / "sweep", SWEEP_SCENES),
                        out, 5, SWEEP_VALUES, after=("scenes/eval",), learned_after=("train/threediff",),
                        device=rc.device, samples=rc.samples)
    per = math.ceil(rc.episodes / rc.eval_scenes)
    jobs += _table5_jobs(sc / "eval", out, per, ("scenes/eval",))
    jobs += _table6_jobs({n: ck / n / "checkpoint.pt" for n in ("threediff", "threediff_wo_f")}, sc / "eval", out,
                         SEQUENCES_PER_SCENE, after=None, device=rc.device, samples=rc.samples)
    # ThreeDiff's own evaluations right after its training, before the other variants': the headline rows come
    # first, and a run stopped part way has them; the refiner's chain (the longest after it) is preferred next
    head = [j for j in jobs
            if j.name.startswith("eval/") and j.name.split("/")[-1] in ("threediff", "threediff" + SEEN)]
    rest = [j for j in jobs if j not in head]
    k = [j.name for j in rest].index("train/threediff") + 1
    return _reading_shipped(rest[:k] + head + _refiner_jobs(rc, sc, ds, ck, out) + rest[k:], ck)


def shipped(run) -> Path:
    """The planner file data_samples/ ships of the training run folder `run` (run/<name>.pt: its checkpoint.pt
    stripped to fp16 EMA weights by `models.checkpoint.strip`), written once, atomically."""
    from ..models.checkpoint import strip

    run = Path(run)
    dst = run / f"{run.name}.pt"
    if not dst.is_file():
        strip(run / "checkpoint.pt", dst)
    return dst


def _reading_shipped(jobs: list[Job], ck: Path) -> list[Job]:
    """`jobs` with every command that names a SHIPPED planner's training checkpoint reading its shipped file
    instead, `shipped` run first (before the job's own `before`, which may read the file: `refined_planner`).
    Training jobs keep their checkpoints: the joint stage continues ThreeDiff's fp32 run."""
    swap = {str(ck / n / "checkpoint.pt"): ck / n / f"{n}.pt" for n in SHIPPED}
    reads = {**swap, **{str(f): f for f in swap.values()}}       # either path of a shipped planner -> its file

    def read_shipped(j: Job) -> Job:
        hits = [reads[str(a)] for a in j.argv if str(a) in reads]
        if not hits or (len(j.argv) > 3 and j.argv[3] == "train"):
            return j
        own = j.before

        def before(files=tuple(hits), own=own):
            for f in files:
                shipped(f.parent)
            if own is not None:
                own()
        return replace(j, argv=[str(swap[str(a)]) if str(a) in swap else a for a in j.argv], before=before)
    return [read_shipped(j) for j in jobs]


def _refiner_jobs(rc: ReproduceConfig, sc: Path, ds: Path, ck: Path, out: Path) -> list[Job]:
    """The paper's refiner trained behind the frozen ThreeDiff (the REFINER_* recipe) and ThreeDiff evaluated with
    it inside (`variants.FRAME`, Table 7) on ThreeDiff's episodes. The planner file it is evaluated as,
    ck/FRAME/planner.pt (`models.checkpoint.with_refiner`), is written right before its evaluations."""
    from ..evaluation.variants import FRAME, goal_types
    from .commands import command_argv, evaluate_argv

    shards, planner, folder = max(1, rc.workers), ck / "threediff" / "threediff.pt", ck / FRAME   # the shipped file
    on = {} if rc.device == "auto" else {"device": rc.device}
    rounds = [Job(f"dagger/{REFINER_ROUND}/{i}", command_argv(
        "dagger", data=ds, scenes=sc / "train", checkpoint=planner, round=REFINER_ROUND,
        episodes_per_scene=DAGGER_EPISODES, per_episode=REFINER_PER_EPISODE, n_samples=rc.samples,
        shard=f"{i}/{shards}", **on), "refiner", after=("train/threediff",)) for i in range(shards)]
    train = Job(f"train/{FRAME}", command_argv("train-refiner", data=ds, out=folder, planner=planner,
                                               dagger=REFINER_ROUND, steps=REFINER_SCHEDULE,
                                               snapshot_every=REFINER_SNAPSHOT_EVERY, threads=1),
                "refiner", after=tuple(j.name for j in rounds))
    per = math.ceil(rc.episodes / rc.eval_scenes)
    evals = [Job(f"eval/{g}/{FRAME}", evaluate_argv(eval_run(
        folder / "planner.pt", sc / "eval", out / "eval" / g / FRAME, g, per, FRAME, device=rc.device,
        samples=rc.samples)), "refiner", after=(train.name,),
        before=lambda: refined_planner(shipped(planner.parent), folder / f"refiner_{REFINER_SNAPSHOT}.pt",
                                       folder / "planner.pt"))
        for g in goal_types(FRAME)]
    return [*rounds, train, *evals]


def refined_planner(planner, refiner, dst) -> Path:
    """`dst`, written once: the planner checkpoint `planner` with the refiner checkpoint `refiner` inside
    (`models.checkpoint.with_refiner`; what reproduce evaluates as `variants.FRAME`)."""
    from ..models.checkpoint import with_refiner

    dst = Path(dst)
    if not dst.is_file():
        dst.parent.mkdir(parents=True, exist_ok=True)
        with_refiner(planner, refiner, dst)
    return dst


def _train_job(variant, rc: ReproduceConfig, ds: Path, ck: Path, after: tuple, stage: str = "variants",
               **more) -> Job:
    """The job training `variant` with the second recipe for rc.train_steps into ck/<name>; `more`: further
    TrainConfig fields (the DAgger rounds it reads, joint steps)."""
    from ..evaluation.variants import RECIPE
    from ..models.planviews import plan_image_view
    from .commands import TrainRun, train_argv

    planner = variant.planner_config(RECIPE)
    if rc.plan_rooms and plan_image_view(planner.plan_view) == "egocentric":
        planner = replace(planner, plan_rooms=True)
    run = TrainRun(str(ds), str(ck / variant.name), planner,
                   variant.train_config(RECIPE, steps=rc.train_steps, **more), device=rc.device)
    return Job(f"train/{variant.name}", train_argv(run), stage, after=after)


def _chain_jobs(rc: ReproduceConfig, sc: Path, ds: Path, ck: Path) -> list[Job]:
    """The DAgger chain (docs/threediff.md; data_samples/README.md has the same commands): round 0,
    DAgger round 1 on its states, round 1, DAgger round 2 on its states."""
    from ..evaluation.variants import CHAIN
    from .commands import command_argv

    shards = max(1, rc.workers)

    on = {} if rc.device == "auto" else {"device": rc.device}          # the command's default: left off

    def dagger(k, planner):
        # one round in `shards` processes over disjoint train scenes: the files one process makes (`dagger --shard`)
        return [Job(f"dagger/{k}/{i}", command_argv("dagger", data=ds, scenes=sc / "train",
                                                    checkpoint=ck / planner / "checkpoint.pt", round=k,
                                                    episodes_per_scene=DAGGER_EPISODES, n_samples=rc.samples,
                                                    shard=f"{i}/{shards}", **on),
                    "chain", after=(f"train/{planner}",)) for i in range(shards)]

    rounds1 = tuple(f"dagger/1/{i}" for i in range(shards))
    return [_train_job(CHAIN["round0"], rc, ds, ck, ("dataset",), "chain"), *dagger(1, "round0"),
            _train_job(CHAIN["round1"], rc, ds, ck, rounds1, "chain"), *dagger(2, "round1")]


def _evaluations(rc: ReproduceConfig, scenes: Path, ck: Path, out: Path) -> list[Job]:
    """The full run's evaluation jobs: ThreeDiff (mean and seen) at rc.episodes per goal type in every eval
    apartment, every other learned row in every N-th apartment with the same episodes per apartment (so its
    episodes are ThreeDiff's, for the paired tables) and at least rc.episodes_other of them."""
    from ..evaluation.variants import JOINT, VARIANTS

    per = math.ceil(rc.episodes / rc.eval_scenes)        # ThreeDiff's episodes per apartment
    every = max(1, rc.eval_scenes * per // max(1, rc.episodes_other))
    while every > 1 and math.ceil(rc.eval_scenes / every) * per < rc.episodes_other:
        every -= 1
    learned = [("threediff", "", per, 1), ("threediff", SEEN, per, 1)]
    learned += [(n, s, per, every) for n in [*VARIANTS, JOINT] if n != "threediff"
                for s in ((SEEN,) if n == "threediff_wo_f" else ()) + ("",)]
    return _eval_jobs(learned, {n: ck / n / "checkpoint.pt" for n in [*VARIANTS, JOINT]}, scenes, out, per,
                      device=rc.device, samples=rc.samples)


def quick_jobs(out, device: str = "auto") -> list[Job]:
    """The evaluation jobs on 3 bundled sample apartments with the bundled planners (not the 2-step student, a kit
    option outside the paper's tables; ThreeDiff also with the bundled refiner inside): one learned episode per
    apartment (every goal type for ThreeDiff, PointNav for the others), one sweep point on 2 apartments, Table
    5's classical rows (one episode per apartment) and Table 6's rows (one sequence of 2 goals in each of the 2);
    device: where the learned agents run (`ReproduceConfig.device`)."""
    from ..evaluation.variants import BUNDLED, FRAME
    from ..samples import (SAMPLE_SCENES, SAMPLES_DIR, THREEDIFF_2STEP_CHECKPOINT, THREEDIFF_CHECKPOINT,
                           THREEDIFF_REFINER_CHECKPOINT)

    out = Path(out)
    scenes = _subset(SAMPLE_SCENES, out / "scenes" / "quick", 3)
    ckpts = {BUNDLED.get(p.stem, p.stem): p for p in sorted(SAMPLES_DIR.glob("*.pt"))
             if p.name != THREEDIFF_2STEP_CHECKPOINT.name}        # the kit's student is no row of the paper's tables
    learned = [(n, s, 1, 1) for n in ckpts for s in (("", SEEN) if n == "threediff" else ("",))]
    jobs = _eval_jobs(learned, ckpts, scenes, out, 2, after=(), quick=True, device=device)
    # the refiner stage's row: the bundled ThreeDiff with the bundled refiner inside, the file written right before
    folder = out / "checkpoints" / FRAME
    frame = _eval_jobs([(FRAME, "", 1, 1)], {FRAME: folder / "planner.pt"}, scenes, out, 2, after=(), quick=True,
                       device=device)
    jobs += [replace(j, stage="refiner", before=lambda: refined_planner(THREEDIFF_CHECKPOINT,
                                                                        THREEDIFF_REFINER_CHECKPOINT,
                                                                        folder / "planner.pt"))
             for j in frame if j.name.endswith(FRAME)]
    two = _subset(SAMPLE_SCENES, out / "scenes" / "quick_sweep", 2)
    jobs += _sweep_jobs(ckpts["threediff"], two, out, 1, {"classical": {"pose_xy": (0.25,)},
                                                         "learned": {"pose_xy": (0.25,)}}, (), (), device=device)
    return jobs + _table5_jobs(scenes, out, 1, ()) + _table6_jobs(ckpts, two, out, 1, after=(), device=device,
                                                                  quick=True)


def eval_run(agent, scenes: Path, folder: Path, goal: str, per_scene: int, label: str = "",
             shard: tuple = (0, 1), sweep: tuple | None = None, device: str = "auto", samples: int | None = None):
    """The `EvalRun` of one of reproduce's evaluations: `agent` on goal type `goal`, `per_scene` episodes per
    apartment, one process, LEARNED_BATCH episodes in lock-step, with the evaluation settings of row `label`
    (`variants.ROWS`; the defaults for any other); device: where a learned agent runs (`ReproduceConfig.device`);
    samples: trajectories per inference (`ReproduceConfig.samples`; None: ProtocolConfig's default)."""
    from ..evaluation.protocol import ProtocolConfig
    from ..evaluation.runner import EvalConfig
    from ..evaluation.variants import ROWS
    from .commands import EvalRun

    more = {} if samples is None else {"n_samples": samples}
    config = EvalConfig(goal_types=(goal,), episodes_per_scene=per_scene,
                        protocol=ProtocolConfig(**{**(ROWS[label].protocol if label in ROWS else {}), **more}))
    return EvalRun(str(agent), str(scenes), str(folder), config, sweep=sweep, workers=1, batch=LEARNED_BATCH,
                   shard=shard, device=device)


def _eval_jobs(learned, ckpts: dict, scenes: Path, out: Path, classical_per_scene: int, after=None,
               quick: bool = False, device: str = "auto", samples: int | None = None) -> list[Job]:
    """Evaluation jobs: (variant, label suffix, episodes per apartment, every N-th apartment) for each learned row
    on its goal types, then the classical agents on PointNav. A learned job waits for its variant's training
    (unless `after`)."""
    from ..evaluation.tables import BASELINE_ROWS
    from ..evaluation.variants import goal_types
    from .commands import evaluate_argv

    jobs = []
    for name, suffix, per_scene, every in learned:
        label = name + suffix
        for goal in goal_types(label, quick=quick):
            run = eval_run(ckpts[name], scenes, out / "eval" / goal / label, goal, per_scene, label,
                           shard=(0, every), device=device, samples=samples)
            jobs.append(Job(f"eval/{goal}/{label}", evaluate_argv(run), "evaluate",
                            after=(f"train/{name}",) if after is None else after))
    for agent, _ in BASELINE_ROWS:
        run = eval_run(agent, scenes, out / "eval" / "point" / agent, "point", classical_per_scene)
        jobs.append(Job(f"eval/point/{agent}", evaluate_argv(run), "evaluate",
                        after=("scenes/eval",) if after is None else after))
    return jobs


def _sweep_jobs(threediff: Path, scenes: Path, out: Path, per_scene: int, values: dict, after: tuple,
                learned_after: tuple, device: str = "auto", samples: int | None = None) -> list[Job]:
    """Sweep jobs: the unperturbed run (zero/0) and each value of values["classical"] for the A* agents and of
    values["learned"] for ThreeDiff (mean and seen); the A* jobs wait for `after`, ThreeDiff's also for
    `learned_after`."""
    from .commands import evaluate_argv

    agents = [("astar-plan", "astar-plan", "classical"), ("astar-plan-depth", "astar-plan-depth", "classical"),
              ("astar-plan-depth-trust", "astar-plan-depth-trust", "classical"),
              ("threediff", threediff, "learned"), ("threediff" + SEEN, threediff, "learned")]
    jobs = []
    for label, agent, kind in agents:
        wait = after if kind == "classical" else (*after, *learned_after)
        points = [("zero", 0, None)] + [(s, v, (s, v)) for s, vs in values[kind].items() for v in vs]
        for sweep, v, point in points:
            run = eval_run(agent, scenes, out / "sweeps" / label / sweep / f"{v:g}", "point", per_scene, label,
                           sweep=point, device=device if kind == "learned" else "auto",
                           samples=samples if kind == "learned" else None)
            jobs.append(Job(f"sweep/{label}/{sweep}/{v:g}", evaluate_argv(run), "sweeps", after=wait))
    return jobs


def _table5_jobs(scenes: Path, out: Path, per_scene: int, after: tuple) -> list[Job]:
    """Table 5's classical rows on object and image goals (TABLE5_AGENTS), `per_scene` episodes per apartment:
    ThreeDiff's episodes. The oracle's row, astar-oracle-goal, is astar-oracle told the goal's position."""
    from ..evaluation.protocol import ProtocolConfig
    from ..evaluation.runner import EvalConfig
    from .commands import EvalRun, evaluate_argv

    jobs = []
    for goal in ("object", "image"):
        for label in TABLE5_AGENTS:
            agent = "astar-oracle" if label == "astar-oracle-goal" else label
            config = EvalConfig(goal_types=(goal,), episodes_per_scene=per_scene,
                                protocol=ProtocolConfig(goal_position_given=agent == "astar-oracle"))
            run = EvalRun(agent, str(scenes), str(out / "eval" / goal / label), config, workers=1)
            jobs.append(Job(f"eval/{goal}/{label}", evaluate_argv(run), "table5", after=after))
    return jobs


def _table6_jobs(ckpts: dict, scenes: Path, out: Path, per_scene: int, after, device: str = "auto",
                 quick: bool = False, samples: int | None = None) -> list[Job]:
    """Table 6's sequence runs (TABLE6_AGENTS) into out/sequences/<label>/: `per_scene` sequences of
    SEQUENCE_GOALS goals (point, object, image in turn) per apartment. A learned job waits for its variant's
    training (unless `after`), a classical one for the eval scenes."""
    from ..evaluation.sequences import SEQUENCE_GOALS
    from .commands import evaluate_argv

    jobs = []
    for label in TABLE6_AGENTS:
        name = label.removesuffix(SEEN)
        learned = name in ckpts
        agent = ckpts[name] if learned else label
        run = eval_run(agent, scenes, out / "sequences" / label, "point", per_scene, label,
                       device=device if learned else "auto", samples=samples if learned else None)
        config = replace(run.config, goal_types=("point", "object", "image"), sequence=2 if quick else SEQUENCE_GOALS)
        run = replace(run, config=config)
        wait = (f"train/{name}",) if learned else ("scenes/eval",)
        jobs.append(Job(f"sequences/{label}", evaluate_argv(run), "table6", after=wait if after is None else after))
    return jobs


def _copy_run(src: Path, dst: Path) -> None:
    """Start run folder `dst` from `src`'s checkpoint and log (once; `train` then resumes it)."""
    if not (dst / "checkpoint.pt").is_file():
        dst.mkdir(parents=True, exist_ok=True)
        for f in ("log.csv", "checkpoint.pt"):
            if (src / f).is_file():
                shutil.copy(src / f, dst / f".{f}.tmp")
                os.replace(dst / f".{f}.tmp", dst / f)


def _subset(scenes: Path, where: Path, n: int) -> Path:
    """A folder of links to the first n scenes of `scenes`. Made when the jobs are built, before the full run's
    eval apartments exist: then the links are to the names they will have (apartment_50000, ...)."""
    where.mkdir(parents=True, exist_ok=True)
    names = [f"apartment_{EVAL_SEED + i:05d}" for i in range(n)] if not scenes.is_dir() else \
        [p.name for p in sorted(q for q in scenes.iterdir() if (q / "scene.json").is_file())[:n]]
    for name in names:
        link = where / name
        if not link.is_symlink():
            link.symlink_to((scenes / name).resolve(), target_is_directory=True)
    return where
