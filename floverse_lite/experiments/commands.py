"""A kit command as data, and the command line made from it.

`reproduce` runs every job as its own process, `python -m floverse_lite COMMAND ...`. The jobs are built
as typed settings, and their command lines are made from those settings here, in one place:

- `TrainRun` (a `train` command: dataset, run folder, `PlannerConfig`, `TrainConfig`) -> `train_argv`;
- `EvalRun` (an `evaluate` command: agent, scenes, output folder, `EvalConfig`, how it runs) -> `evaluate_argv`;
- `DaggerRun` (a `dagger` round's settings, as `dagger --config` reads them back);
- `command_argv(command, **options)` for the commands whose options are passed as they are (scenes,
  collect, dagger).

Every option name these write is in FLAGS (command -> {setting: option}), the one table to change when an
option is renamed. A setting at its config's default is left off the line: the command then takes the
same default (`train` and `evaluate` fall back on the config dataclasses' defaults). A setting no option
can express (e.g. `TrainConfig.clip`) raises ValueError rather than being dropped. Parsing a line made here
with the command's own parser gives back the same settings (tests/test_experiments.py checks it).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, fields

from ..evaluation.protocol import ProtocolConfig
from ..evaluation.runner import EvalConfig
from ..models.planner import PlannerConfig
from ..train.trainer import TrainConfig

# the command-line spelling of each setting, per command (setting: a config field, or a run's own setting)
FLAGS = {
    "scenes": {"n": "--n", "seed": "--seed", "out": "--out", "appearance": "--appearance"},
    "collect": {"scenes": "--scenes", "out": "--out", "episodes_per_scene": "--episodes-per-scene",
                "workers": "--workers"},
    "dagger": {"data": "--data", "scenes": "--scenes", "checkpoint": "--checkpoint", "round": "--round",
               "episodes_per_scene": "--episodes-per-scene", "shard": "--shard", "device": "--device",
               "per_episode": "--per-episode", "n_samples": "--samples"},
    "train-refiner": {"data": "--data", "out": "--out", "planner": "--planner", "dagger": "--dagger",
                      "steps": "--steps", "snapshot_every": "--snapshot-every", "threads": "--threads"},
    "train": {"data": "--data", "out": "--out", "size": "--size", "plan_view": "--plan-view",
              "modalities": "--modalities", "planner_field": "--set",
              "steps": "--steps", "batch_size": "--batch-size", "lr": "--lr", "eval_every": "--eval-every",
              "max_episodes": "--max-episodes", "threads": "--threads", "recovery": "--recovery",
              "dagger": "--dagger", "dagger_path": "--dagger-path", "refiner": "--refiner",
              "refiner_steps": "--refiner-steps", "refiner_standin": "--refiner-standin", "seed": "--seed",
              "device": "--device"},
    "evaluate": {"agent": "--agent", "scenes": "--scenes", "out": "--out", "workers": "--workers", "device": "--device",
                 "batch": "--batch", "shard": "--shard", "refine": "--no-refiner", "sweep": "--sweep",
                 "goal_types": "--goal-types", "episodes_per_scene": "--episodes-per-scene", "seed": "--seed",
                 "resolution": "--resolution", "plan": "--plan", "plan_shift": "--plan-shift",
                 "plan_rotate": "--plan-rotate", "plan_scale": "--plan-scale", "n_samples": "--samples",
                 "sampler": "--sampler", "denoise_steps": "--denoise-steps", "max_steps": "--max-steps",
                 "aggregation": "--aggregation", "safety": "--no-safety", "oracle_recovery": "--oracle-recovery",
                 "goal_position_given": "--goal-position-given", "pose_noise": "--pose-noise",
                 "sequence": "--sequence"},
}


@dataclass(frozen=True)
class TrainRun:
    """One `train` command: the dataset, the run folder and the resolved configs."""

    data: str                                                     # dataset folder written by `collect`
    out: str                                                      # run folder (checkpoint.pt, log.csv, run.json)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    device: str = "auto"              # where it trains (`models.device`; not a setting of the run, not in run.json)


@dataclass(frozen=True)
class DaggerRun:
    """One `dagger` round's settings (the scene folder, the episodes per scene and how it runs aside)."""

    data: str                                                     # dataset folder the round adds to
    checkpoint: str                                               # the planner run (a `train` checkpoint)
    round: int                                                    # K >= 1: the dagger_<K> files
    per_episode: int = 8                                          # visited states labelled per episode
    contact_share: float = 0.5                                    # fraction of them right after a collision
    seed: int = 0
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)


@dataclass(frozen=True)
class EvalRun:
    """One `evaluate` command: agent, scenes, output folder, the evaluation config and how it runs."""

    agent: str                                                    # a baseline name or a checkpoint file
    scenes: str                                                   # folder of scene folders
    out: str                                                      # output folder
    config: EvalConfig = field(default_factory=EvalConfig)
    sweep: tuple | None = None        # (name, value): one robustness sweep point set over `config` (`sweeps`)
    refine: bool = True               # learned agents: run the refiner
    workers: int = 1                  # parallel processes (records do not depend on it)
    batch: int = 8                    # learned agents' episodes in lock-step (records do not depend on it)
    shard: tuple = (0, 1)             # (i, n): every n-th scene from the i-th
    device: str = "auto"              # where learned agents run (`models.device`; records do not depend on it)

    def resolved(self) -> EvalConfig:
        """The config the evaluation runs with: `config`, with the sweep point set when there is one."""
        if self.sweep is None:
            return self.config
        from ..evaluation.sweeps import sweep_config

        return sweep_config(self.config, self.sweep[0], float(self.sweep[1]))


def cli(*argv) -> list[str]:
    """The command line of `python -m floverse_lite ARGV...` in this interpreter."""
    return [sys.executable, "-m", "floverse_lite", *map(str, argv)]


def command_argv(command: str, **options) -> list[str]:
    """`command`'s line with each of `options` (setting=value, spelled by FLAGS[command]) given as it is."""
    flags = FLAGS[command]
    unknown = sorted(set(options) - set(flags))
    if unknown:
        raise ValueError(f"{command}: no option for {unknown}; the settings with options are {sorted(flags)}")
    return cli(command, *(a for k, v in options.items() for a in (flags[k], _text(v))))


def train_argv(run: TrainRun) -> list[str]:
    """The `train` command line that trains `run` (see the module docstring)."""
    f, p = FLAGS["train"], run.planner
    if p.name not in ("lite", "paper"):
        raise ValueError(f"planner config name {p.name!r} is not a size preset ('lite' or 'paper'); `train` "
                         "builds every planner from one")
    preset = PlannerConfig.named(p.name)
    argv = [f["data"], run.data, f["out"], run.out, f["size"], p.name]
    if p.plan_view != preset.plan_view:
        argv += [f["plan_view"], p.plan_view]
    if p.modalities != preset.modalities:
        argv += [f["modalities"], ",".join(p.modalities)]
    for k in (x.name for x in fields(p) if x.name not in ("name", "plan_view", "modalities")):
        if getattr(p, k) != getattr(preset, k):
            argv += [f["planner_field"], f"{k}={_text(getattr(p, k))}"]
    argv += [] if run.device == "auto" else [f["device"], run.device]      # the command's default: left off
    return cli("train", *argv, *_train_options(run.train, f))


def _train_options(t: TrainConfig, f: dict) -> list:
    """The options of `train` that give TrainConfig `t` (those at their default left off)."""
    base, argv = TrainConfig(), []
    for k in (x.name for x in fields(t)):
        v = getattr(t, k)
        if v == getattr(base, k):
            continue
        if k == "refiner_steps":
            argv += [f["refiner"], f["refiner_steps"], v]
        elif k not in f:
            settable = sorted(set(f) & {x.name for x in fields(t)})
            raise ValueError(f"TrainConfig.{k}={v!r} has no `train` option (the options set {settable}); keep it "
                             f"at its default {getattr(base, k)!r}")
        elif isinstance(v, bool):
            argv += [f[k]] if v else []
        else:
            argv += [f[k], v]
    return [_text(a) for a in argv]


def evaluate_argv(run: EvalRun) -> list[str]:
    """The `evaluate` command line that runs `run` (see the module docstring)."""
    f, c, base = FLAGS["evaluate"], run.config, EvalConfig()
    argv = [f["agent"], run.agent, f["scenes"], run.scenes, f["out"], run.out, f["workers"], run.workers,
            f["batch"], run.batch, f["shard"], f"{run.shard[0]}/{run.shard[1]}"]
    argv += [] if run.refine else [f["refine"]]
    argv += [] if run.device == "auto" else [f["device"], run.device]      # the command's default: left off
    for k, v in _changed(c, base, f, skip=("protocol",)):
        argv += [f[k], ",".join(v) if k == "goal_types" else _degrees(v) if k == "plan_rotate" else v]
    argv += _protocol_options(c.protocol, f)
    if run.sweep is not None:
        argv += [f["sweep"], run.sweep[0], float(run.sweep[1])]
    return cli("evaluate", *map(_text, argv))


def _protocol_options(p: ProtocolConfig, f: dict) -> list:
    """The options of `evaluate` that give ProtocolConfig `p` (those at their default left off)."""
    from ..evaluation.protocol import SAMPLER_STEPS

    base, argv = ProtocolConfig(), []
    if (p.pose_noise_xy, p.pose_noise_yaw) != (base.pose_noise_xy, base.pose_noise_yaw):
        argv += [f["pose_noise"], p.pose_noise_xy, _degrees(p.pose_noise_yaw)]
    # --sampler S alone takes S's own steps (SAMPLER_STEPS); --denoise-steps only where they differ
    own = SAMPLER_STEPS[p.sampler] if p.sampler != base.sampler else base.denoise_steps
    argv += [f["sampler"], p.sampler] if p.sampler != base.sampler else []
    if p.denoise_steps != own:
        if p.denoise_steps is None:
            raise ValueError(f"ProtocolConfig(sampler={p.sampler!r}, denoise_steps=None) has no `evaluate` option; "
                             "give the trained steps as denoise_steps")
        argv += [f["denoise_steps"], p.denoise_steps]
    skip = ("pose_noise_xy", "pose_noise_yaw", "sampler", "denoise_steps")
    for k, v in _changed(p, base, f, skip=skip):
        argv += [f[k]] if isinstance(v, bool) else [f[k], v]     # safety=False is --no-safety
    return argv


def _changed(config, base, flags: dict, skip=()) -> list:
    """[(field, value)] of the fields of `config` (a dataclass) that differ from `base`, in field order; a
    ValueError for one that `evaluate` has no option for (`flags`), naming it and its default."""
    out = []
    for k in (x.name for x in fields(config) if x.name not in skip):
        v = getattr(config, k)
        if v == getattr(base, k):
            continue
        if k not in flags:
            raise ValueError(f"{type(config).__name__}.{k}={v!r} has no `evaluate` option; keep it at its default "
                             f"{getattr(base, k)!r}")
        out.append((k, v))
    return out


def _text(v) -> str:
    """A value as the command line spells it: floats exactly (repr), tuples comma-separated, booleans as
    true/false (`PlannerConfig.with_options`)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (tuple, list)):
        return ",".join(map(_text, v))
    return repr(v) if isinstance(v, float) else str(v)


def _degrees(rad: float) -> str:
    """An angle in radians as the degrees an option takes, chosen so that math.radians gives `rad` back
    exactly (the nearest float in degrees, moved by a unit in the last place when it does not). Every angle
    made from degrees (the options, the sweeps) has one; ValueError for one that has none."""
    d = math.degrees(rad)
    for _ in range(8):
        back = math.radians(d)
        if back == rad:
            return repr(d)
        d = math.nextafter(d, math.inf if back < rad else -math.inf)
    raise ValueError(f"angle {rad!r} rad is not math.radians of any degree value, so the command line (in degrees) "
                     "cannot give it exactly; use math.radians(DEGREES)")
