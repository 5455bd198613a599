"""The resolved configuration a run folder holds, written as JSON and read back into the config dataclasses.

- `train` writes OUT/run.json (`train.trainer.run_manifest`: the `PlannerConfig` as "model", the
  `TrainConfig` as "train", the dataset as "data"); `train --config OUT/run.json` reads it back
  (`load_train_run`) and trains the same run again.
- `evaluate` writes OUT/run.json (`evaluation.runner`), whose "config" is the `EvalConfig`;
  `evaluate --config OUT/run.json` reads it back (`load_eval_config`).

A file of another command, a field the dataclass does not have or a value it refuses is a ValueError naming
the file and what to do.
"""
from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

from ..evaluation.protocol import ProtocolConfig
from ..evaluation.runner import RUN_FORMAT, EvalConfig
from ..fileio import atomic_write_json
from ..models.planner import PlannerConfig
from ..train.trainer import RUN_FORMAT as TRAIN_FORMAT
from ..train.trainer import TrainConfig, run_manifest
from .commands import TrainRun

WRITTEN_BY = {TRAIN_FORMAT: "`train` (a training run folder's run.json)",
              RUN_FORMAT: "`evaluate` (an evaluation folder's run.json)"}


def save_train_config(run: TrainRun) -> Path:
    """Write `run`'s resolved configuration to RUN/run.json as `train` writes it before its first step
    (atomically); returns the path."""
    return atomic_write_json(Path(run.out) / "run.json", run_manifest(run.data, run.planner, run.train))


def load_train_run(path) -> TrainRun:
    """The `TrainRun` saved in `path` (a training run's run.json); its `out` is the folder the file is in."""
    p, d = _read(path, TRAIN_FORMAT, "train --config takes a training run folder's run.json")
    _known(p, "the file", d, {"format", "data", "model", "train", "kit"})
    _known(p, "'model'", d.get("model", {}), {f.name for f in fields(PlannerConfig)})
    _known(p, "'train'", d.get("train", {}), {f.name for f in fields(TrainConfig)})
    try:
        planner = PlannerConfig.from_dict(d.get("model", {}))
        train = TrainConfig(**d.get("train", {}))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{p}: {e}") from None
    if "data" not in d:
        raise ValueError(f"{p} names no dataset ('data'); pass --data")
    return TrainRun(data=d["data"], out=str(p.parent), planner=planner, train=train)


def load_eval_config(path) -> EvalConfig:
    """The `EvalConfig` of an evaluation folder's run.json at `path`."""
    p, d = _read(path, RUN_FORMAT, "evaluate --config takes an evaluation folder's run.json")
    if not isinstance(d.get("config"), dict):
        raise ValueError(f"{p} holds no evaluation config ('config'); was it written by `evaluate`?")
    try:
        return eval_config_from_json(d["config"])
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from None


def eval_config_from_json(d: dict) -> EvalConfig:
    """`EvalConfig.to_json()`'s dict back as an EvalConfig (an unknown field is a ValueError naming the fields)."""
    d = dict(d)
    _known("the evaluation config", "it", d, {f.name for f in fields(EvalConfig)})
    protocol = dict(d.pop("protocol", {}))
    _known("the evaluation config", "'protocol'", protocol, {f.name for f in fields(ProtocolConfig)})
    if "goal_types" in d:
        d["goal_types"] = tuple(d["goal_types"])
    return EvalConfig(**d, protocol=ProtocolConfig(**protocol))


def _read(path, fmt: str, usage: str) -> tuple[Path, dict]:
    """(path, its JSON object), checked to be a file of format `fmt`."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"config file {p} does not exist; {usage}")
    try:
        d = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{p} is not JSON ({e}); {usage}") from None
    if not isinstance(d, dict) or d.get("format") != fmt:
        got = d.get("format") if isinstance(d, dict) else None
        whose = f"a file of {WRITTEN_BY[got]}" if got in WRITTEN_BY else f"not a run's configuration (format {got!r})"
        raise ValueError(f"{p} is {whose}; {usage}")
    return p, d


def _known(where, part: str, d: dict, known: set) -> None:
    unknown = sorted(set(d) - known)
    if unknown:
        raise ValueError(f"{where}: {part} has unknown fields {unknown}; the fields are {sorted(known)}")
