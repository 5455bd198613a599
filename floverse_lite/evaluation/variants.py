"""The planner variants of the paper's ablations and the recipe they are trained with, as typed configs.

A variant is a `Variant`: its name (its run folder under `reproduce`'s DIR/checkpoints/, and the agent folder
of its evaluations, DIR/eval/<goal>/<name>/), its row in the tables, the goal types it is evaluated on (a
single-modality planner only on its own, as in Table 3) and what it changes in the recipe: fields of
`models.planner.PlannerConfig` and of `train.trainer.TrainConfig`. A recipe is a `Recipe`: the model size
preset and the fields every variant trained with it shares. So a training run is data,

    planner = variant.planner_config(RECIPE)              # PlannerConfig
    train = variant.train_config(RECIPE, steps=2500)      # TrainConfig

and the command that trains it is made from those configs (`floverse_lite.experiments.commands.train_argv`).

Evaluation folders that are not trained variants (the kit's other rows) have titles in EXTRA_ROWS; those
that evaluate a variant under other evaluation settings are a `Row` in ROWS (the variant, and the
`ProtocolConfig` fields it changes), and a label NAME-no-refiner is NAME's planner without its refiner
(Table 7). `checkpoint_name(path)` says which
variant a checkpoint file is (BUNDLED names the bundled planners of data_samples/ and the first recipe's files).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from ..models.planner import PlannerConfig
from ..train.trainer import TrainConfig

ALL_GOALS = ("point", "image", "object")
NO_REFINER = "-no-refiner"          # label suffix of a planner evaluated without its refiner
JOINT = "threediff_joint_refiner"   # ThreeDiff continued with the joint planner + refiner stage (§5.3, Table 7)
FRAME = "threediff_frame_refiner"   # ThreeDiff with the paper's refiner (§5.2) trained behind it, frozen, on its
                                   # own plans (`train.own_plans`; Table 7)
SIZES = ("lite", "paper")           # the PlannerConfig presets (`PlannerConfig.named`)


def _check_fields(what: str, kind, given: dict) -> None:
    """ValueError naming the fields of `given` that `kind` (a config dataclass) does not have."""
    known = [f.name for f in fields(kind)]
    bad = sorted(set(given) - set(known))
    if bad:
        raise ValueError(f"{what}: {bad} are not {kind.__name__} fields; the fields are {known}")


@dataclass(frozen=True)
class Recipe:
    """A training recipe: a model size preset and the planner and training fields common to its variants."""

    name: str
    size: str = "lite"                                                # one of SIZES
    planner: dict = field(default_factory=dict, hash=False)           # PlannerConfig fields over the preset
    train: dict = field(default_factory=dict, hash=False)             # TrainConfig fields over its defaults

    def __post_init__(self):
        if self.size not in SIZES:
            raise ValueError(f"recipe {self.name!r}: size must be one of {SIZES}, not {self.size!r}")
        _check_fields(f"recipe {self.name!r}", PlannerConfig, self.planner)
        _check_fields(f"recipe {self.name!r}", TrainConfig, self.train)


@dataclass(frozen=True)
class Variant:
    """A planner variant: its name, table row, goal types and what it changes in a recipe."""

    name: str                                                         # its run and evaluation folder name
    title: str                                                        # its row name in the tables
    goals: tuple = ALL_GOALS                                          # goal types it is evaluated on
    planner: dict = field(default_factory=dict, hash=False)           # PlannerConfig fields over the recipe's
    train: dict = field(default_factory=dict, hash=False)             # TrainConfig fields over the recipe's

    def __post_init__(self):
        bad = [g for g in self.goals if g not in ALL_GOALS]
        if bad or not self.goals:
            raise ValueError(f"variant {self.name!r}: goals must be some of {ALL_GOALS}, got {self.goals}")
        _check_fields(f"variant {self.name!r}", PlannerConfig, self.planner)
        _check_fields(f"variant {self.name!r}", TrainConfig, self.train)

    def planner_config(self, recipe: Recipe) -> PlannerConfig:
        """The planner this variant trains under `recipe`: the size preset, the recipe's fields, then its own."""
        return PlannerConfig.named(recipe.size, **{**recipe.planner, **self.planner})

    def train_config(self, recipe: Recipe, **more) -> TrainConfig:
        """Its training settings under `recipe`: TrainConfig's defaults, the recipe's, its own, then `more`
        (what the run adds: its steps, the DAgger rounds it reads)."""
        _check_fields(f"variant {self.name!r}", TrainConfig, more)
        return replace(TrainConfig(), **{**recipe.train, **self.train, **more})


# the second recipe (README, "The second recipe"; `reproduce` adds the steps and the DAgger rounds): one 64 px
# depth frame as the token, the walked path, U-Net 32/64/128 x 2
RECIPE = Recipe("second", "lite",
                planner={"history": 1, "obs_rgb": False, "path_points": 8, "image_size": 64,
                         "down_dims": (32, 64, 128), "unet_blocks": 2, "route_lookahead": 2.0},
                train={"batch_size": 128, "lr": 1e-3, "eval_every": 250, "threads": 1})

VARIANTS = {v.name: v for v in (
    Variant("threediff", "ThreeDiff", planner={"plan_view": "ego_route"}),
    Variant("threediff_wo_f", "ThreeDiff w/o F", planner={"plan_view": "none"}),
    Variant("point_only", "Point-only", ("point",), planner={"plan_view": "ego_route", "modalities": ("point",)}),
    Variant("image_only", "Image-only", ("image",), planner={"plan_view": "ego_route", "modalities": ("image",)}),
    Variant("object_only", "Object-only", ("object",),
            planner={"plan_view": "ego_route", "modalities": ("object",)}),
    Variant("threediff_global", "ThreeDiff, global plan view", planner={"plan_view": "global"}),
    Variant("threediff_egocentric", "ThreeDiff, egocentric plan view", planner={"plan_view": "egocentric"}))}

# the second recipe's DAgger chain (README, "The second recipe"): a point-only round-0 planner on the expert's
# samples, then the round-1 all-goal planner on those and DAgger round 1, its DAgger states' walked path left out
CHAIN = {v.name: v for v in (
    Variant("round0", "DAgger chain: round-0 planner (point goals, expert samples)", ("point",),
            planner={"modalities": ("point",)}),
    Variant("round1", "DAgger chain: round-1 planner (all goals, + DAgger 1)", planner={"plan_view": "ego_route"},
            train={"dagger": 1, "dagger_path": "none"}))}



@dataclass(frozen=True)
class Row:
    """An evaluated row that is a trained variant's planner under other evaluation settings (its title is in
    EXTRA_ROWS)."""

    name: str                                                         # its evaluation folder name
    variant: str                                                      # the variant whose planner it evaluates
    protocol: dict = field(default_factory=dict, hash=False)          # ProtocolConfig fields over the defaults

    def __post_init__(self):
        from .protocol import ProtocolConfig

        _check_fields(f"row {self.name!r}", ProtocolConfig, self.protocol)


# the rows that evaluate a variant with another sample aggregation (`aggregation`; README, "Evaluation")
ROWS = {r.name: r for r in (
    Row("threediff-seen", "threediff", {"aggregation": "seen"}),
    Row("threediff_wo_f-seen", "threediff_wo_f", {"aggregation": "seen"}),
    Row("threediff-safest", "threediff", {"aggregation": "safest"}),
    Row("threediff-sample", "threediff", {"aggregation": "sample"}))}

# row names of evaluation folders that are not trained variants (README, "Evaluation")
EXTRA_ROWS = {"threediff-safest": "ThreeDiff, safest sample", "threediff-sample": "ThreeDiff, one sample",
              "threediff_joint_refiner": "ThreeDiff, joint refiner (§5.3)",
              "threediff_frame_refiner": "ThreeDiff, refiner trained behind the frozen planner (§5.2)",
              "threediff_recovery": "ThreeDiff, recovery samples",
              "threediff_round1": "ThreeDiff, one DAgger round",
              "threediff-seen": "ThreeDiff, seen-obstacle check",
              "threediff_wo_f-seen": "ThreeDiff w/o F, seen-obstacle check",
              "threediff_r1": "ThreeDiff, first recipe", "threediff_r1_wo_f": "ThreeDiff w/o F, first recipe"}
# checkpoint file stems and the variants they are: the bundled planners of data_samples/ (what `reproduce --quick`
# evaluates), the second recipe's ThreeDiff and w/o F, and the file names of the first recipe's planners, which are
# not bundled (data_samples/README.md has their commands; in data_samples/results/eval/ the first recipe's own tables
# name its planners threediff and threediff_wo_f, as they were made)
BUNDLED = {"threediff": "threediff", "threediff_wo_f": "threediff_wo_f", "planner_lite_route": "threediff_r1",
           "planner_lite_none": "threediff_r1_wo_f"}


def title(name: str) -> str:
    """The table row of a variant or extra evaluation folder `name` (the name itself when unknown)."""
    return VARIANTS[name].title if name in VARIANTS else EXTRA_ROWS.get(name, name)


def goal_types(name: str, refine: bool = True, quick: bool = False) -> tuple:
    """The goal types variant `name` is evaluated on (unknown names: all three).

    quick (a smoke run): every goal type for ThreeDiff with its refiner, only the first for the rest.
    """
    goals = VARIANTS[name].goals if name in VARIANTS else ALL_GOALS
    return goals if not quick or (name == "threediff" and refine) else goals[:1]


def checkpoint_name(path) -> str:
    """A checkpoint's variant name: its file stem (a bundled planner's variant), or its run folder's name for
    NAME/checkpoint.pt."""
    p = Path(path)
    return p.parent.name if p.name == "checkpoint.pt" else BUNDLED.get(p.stem, p.stem)
