"""The resolved configuration a run folder holds, written as JSON and read back into the config dataclasses.

- `train` writes OUT/run.json (`train.trainer.run_manifest`: the `PlannerConfig` as "model", the
  `TrainConfig` as "train", the dataset as "data"); `train --config OUT/run.json` reads it back
  (`load_train_run`) and trains the same run again.
- `evaluate` writes OUT/run.json (`evaluation.runner`), whose "config" is the `EvalConfig`;
  `evaluate --config OUT/run.json` reads it back (`load_eval_config`).
- `collect` writes DATA/dataset.json (`data.collect`), whose "config" is the `CollectConfig`;
  `collect --config DATA/dataset.json` reads it back (`load_collect_config`).
- `dagger` writes DATA/dagger_<K>.json (`evaluation.dagger`), the round's settings and counts, with no
  "format" field (it is known by its fields); `dagger --config DATA/dagger_<K>.json` reads the settings back
  (`load_dagger_run`), the dataset being the folder the file is in.
- `develop` writes RUN/develop_train.json, train's options as given on its command line (None: left out),
  also with no "format" field; `develop --config RUN/develop_train.json` reads them back
  (`load_develop_options`), and its training run's RUN/run.json is train's file.

A file of another command, a field the dataclass does not have or a value it refuses is a ValueError naming
the file and what to do.
"""
from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

from ..data.collect import DATASET_FORMAT, CollectConfig
from ..data.episodes import EpisodeConfig
from ..evaluation.dagger import ROUND_FREE
from ..evaluation.protocol import ProtocolConfig
from ..evaluation.runner import RUN_FORMAT, EvalConfig
from ..fileio import atomic_write_json
from ..geometry.navmap import NavMapConfig
from ..models.planner import PlannerConfig
from ..provenance import SHOWN_HASH, file_sha256
from ..train.trainer import RUN_FORMAT as TRAIN_FORMAT
from ..train.trainer import TrainConfig, run_manifest
from .commands import DaggerRun, TrainRun

# the files that have no "format" field, known by the fields they always hold
DAGGER_ROUND = "dagger round"
DEVELOP_TRAIN = "develop options"
SHAPES = {DAGGER_ROUND: {"round", "per_episode", "contact_share", "protocol"},
          DEVELOP_TRAIN: {"data", "config", "size", "steps", "planner_options"}}
WRITTEN_BY = {TRAIN_FORMAT: "`train` (a training run folder's run.json)",
              RUN_FORMAT: "`evaluate` (an evaluation folder's run.json)",
              DATASET_FORMAT: "`collect` (a dataset folder's dataset.json)",
              DAGGER_ROUND: "`dagger` (a dataset folder's dagger_<K>.json)",
              DEVELOP_TRAIN: "`develop` (a development run folder's develop_train.json)"}
# the settings of a DAgger round in its dagger_<K>.json (the rest are counts, or say what ran and how)
DAGGER_SETTINGS = ("round", "checkpoint", "seed", "per_episode", "contact_share", "protocol")


def save_train_config(run: TrainRun) -> Path:
    """Write `run`'s resolved configuration to RUN/run.json as `train` writes it before its first step
    (atomically); returns the path."""
    return atomic_write_json(Path(run.out) / "run.json", run_manifest(run.data, run.planner, run.train))


def load_train_run(path) -> TrainRun:
    """The `TrainRun` saved in `path` (a training run's run.json); its `out` is the folder the file is in."""
    p, d = _read(path, TRAIN_FORMAT, "train --config takes a training run folder's run.json")
    _known(p, "the file", d, {"format", "data", "model", "train", "kit", "init"})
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


def load_collect_config(path) -> CollectConfig:
    """The `CollectConfig` of a dataset folder's dataset.json at `path` (its expert's `EpisodeConfig` and
    navigable-map settings included)."""
    p, d = _read(path, DATASET_FORMAT, "collect --config takes a dataset folder's dataset.json")
    c = d.get("config")
    if not isinstance(c, dict):
        raise ValueError(f"{p} records no settings ('config'); give collect its options instead of --config")
    c = dict(c)
    _known(p, "'config'", c, {f.name for f in fields(CollectConfig)})
    episode = dict(c.pop("episode", {}))
    _known(p, "'config.episode'", episode, {f.name for f in fields(EpisodeConfig)})
    navmap = episode.pop("navmap", {})
    _known(p, "'config.episode.navmap'", navmap, {f.name for f in fields(NavMapConfig)})
    if "goal_types" in c:
        c["goal_types"] = tuple(c["goal_types"])
    try:
        return CollectConfig(**c, episode=EpisodeConfig(**episode, navmap=NavMapConfig(**navmap)))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{p}: {e}") from None


def load_dagger_run(path, check_checkpoint: bool = True) -> DaggerRun:
    """The settings of the DAgger round whose dagger_<K>.json is at `path`; its `data` is the folder the file
    is in (the dataset the round was added to).

    check_checkpoint: refuse (ValueError) when the checkpoint file the round names holds other bytes than those
    the round was made with (its recorded sha256); pass False when another checkpoint is given in its place.
    """
    p, d = _read(path, DAGGER_ROUND, "dagger --config takes a dataset folder's dagger_<K>.json")
    _known(p, "the file", d, {*DAGGER_SETTINGS, "fingerprint", *(k.split(".")[0] for k in ROUND_FREE)})
    missing = [k for k in DAGGER_SETTINGS if k not in d]
    if missing:
        raise ValueError(f"{p} lacks the settings {missing}; give dagger its options instead of --config")
    if not isinstance(d["protocol"], dict):
        raise ValueError(f"{p}: 'protocol' must be a ProtocolConfig's fields, not {d['protocol']!r}")
    _known(p, "'protocol'", d["protocol"], {f.name for f in fields(ProtocolConfig)})
    try:
        run = DaggerRun(data=str(p.parent), checkpoint=d["checkpoint"], round=d["round"],
                        per_episode=d["per_episode"], contact_share=d["contact_share"], seed=d["seed"],
                        protocol=ProtocolConfig(**d["protocol"]))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{p}: {e}") from None
    want = (d.get("fingerprint") or {}).get("sha256")
    if check_checkpoint and want and Path(run.checkpoint).is_file():
        got = file_sha256(run.checkpoint)
        if got != want:
            raise ValueError(f"{p}: checkpoint {run.checkpoint} holds other weights than the round was made with "
                             f"(sha256 {want[:SHOWN_HASH]} -> {got[:SHOWN_HASH]}); give --checkpoint to run a "
                             "round with the file as it is")
    return run


def load_develop_options(path, options) -> dict:
    """{option: value} of a development run's develop_train.json at `path`: train's options as the `develop`
    command line gave them (None: left out). `options` names train's options (argparse's dest names); a
    field that is not one of them is a ValueError."""
    p, d = _read(path, DEVELOP_TRAIN, "develop --config takes a development run folder's develop_train.json "
                                      "or a training run folder's run.json")
    _known(p, "the file", d, set(options))
    return d


def config_kind(path) -> str | None:
    """The kind of configuration file at `path` (a key of WRITTEN_BY), or None when it is none of them (or
    cannot be read)."""
    try:
        return _kind(json.loads(Path(path).read_text()))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None


def _kind(d) -> str | None:
    if not isinstance(d, dict):
        return None
    if "format" in d:
        return d["format"] if d["format"] in WRITTEN_BY else None
    return next((kind for kind, keys in SHAPES.items() if keys <= set(d)), None)


def _read(path, kind: str, usage: str) -> tuple[Path, dict]:
    """(path, its JSON object), checked to be a file of `kind` (a key of WRITTEN_BY)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"config file {p} does not exist; {usage}")
    try:
        d = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{p} is not JSON ({e}); {usage}") from None
    got = _kind(d)
    if got != kind:
        fmt = d.get("format") if isinstance(d, dict) else None
        whose = f"a file of {WRITTEN_BY[got]}" if got else f"not a run's configuration (format {fmt!r})"
        raise ValueError(f"{p} is {whose}; {usage}")
    return p, d


def _known(where, part: str, d: dict, known: set) -> None:
    unknown = sorted(set(d) - known)
    if unknown:
        raise ValueError(f"{where}: {part} has unknown fields {unknown}; the fields are {sorted(known)}")
