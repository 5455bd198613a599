"""The planner variants of the paper's ablations: their names, `train` options, goal types and table titles.

A variant is a name (its run folder under `reproduce`'s DIR/checkpoints/, and the agent folder of its
evaluations, DIR/eval/<goal>/<name>/):

    VARIANTS[name] = Variant(title, train_args, goals)

- `title`: its row in the tables (`tables.paper_tables`);
- `train_args`: what `python -m floverse_lite train` is given beyond the common recipe;
- `goals`: the goal types it is evaluated on (a single-modality planner only on its own, as in Table 3).

Evaluation folders that are not trained variants (the kit's other rows) have titles in EXTRA_ROWS; a
label NAME-no-refiner is NAME's planner without its refiner (Table 6). `checkpoint_name(path)` says which
variant a checkpoint file is (the bundled planners of data_samples/ are named in BUNDLED).
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

ALL_GOALS = ("point", "image", "object")
NO_REFINER = "-no-refiner"          # label suffix of a planner evaluated without its refiner
JOINT = "threediff_joint_refiner"   # ThreeDiff continued with the joint planner + refiner stage (§5.3, Table 6)


class Variant(NamedTuple):
    title: str                      # row name in the tables
    train_args: tuple               # `train` command-line options beyond the common recipe
    goals: tuple                    # goal types it is evaluated on


VARIANTS = {"threediff": Variant("ThreeDiff", ("--plan-view", "ego_route"), ALL_GOALS),
            "threediff_wo_f": Variant("ThreeDiff w/o F", ("--plan-view", "none"), ALL_GOALS),
            "point_only": Variant("Point-only", ("--plan-view", "ego_route", "--modalities", "point"), ("point",)),
            "image_only": Variant("Image-only", ("--plan-view", "ego_route", "--modalities", "image"), ("image",)),
            "object_only": Variant("Object-only", ("--plan-view", "ego_route", "--modalities", "object"),
                                   ("object",)),
            "threediff_global": Variant("ThreeDiff, global plan view", ("--plan-view", "global"), ALL_GOALS),
            "threediff_egocentric": Variant("ThreeDiff, egocentric plan view", ("--plan-view", "egocentric"),
                                            ALL_GOALS)}
# the second recipe's `train` options common to every variant (README, "The second recipe"; `reproduce` adds
# --steps and each variant's own options): one 64 px depth frame as the token, the walked path, U-Net 32/64/128 x 2
RECIPE_ARGS = ("--set", "history=1", "--set", "obs_rgb=false", "--set", "path_points=8", "--set", "image_size=64",
               "--set", "down_dims=32,64,128", "--set", "unet_blocks=2", "--set", "route_lookahead=2.0",
               "--batch-size", "128", "--lr", "1e-3", "--eval-every", "250", "--threads", "1")
# row names of evaluation folders that are not trained variants (README, "Evaluation")
EXTRA_ROWS = {"threediff-safest": "ThreeDiff, safest sample", "threediff-sample": "ThreeDiff, one sample",
              "threediff_joint_refiner": "ThreeDiff, joint refiner (§5.3)",
              "threediff_recovery": "ThreeDiff, recovery samples",
              "threediff_round1": "ThreeDiff, one DAgger round",
              "threediff-seen": "ThreeDiff, seen-obstacle check",
              "threediff_wo_f-seen": "ThreeDiff w/o F, seen-obstacle check",
              "threediff_r1": "ThreeDiff, first recipe", "threediff_r1_wo_f": "ThreeDiff w/o F, first recipe"}
# the bundled planners of data_samples/ (what `reproduce --quick` evaluates) and the variants they are: the second
# recipe's ThreeDiff and w/o F, and the first recipe's (README, "The second recipe"; in data_samples/results/eval/
# the first recipe's own tables name its planners threediff and threediff_wo_f, as they were made)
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

