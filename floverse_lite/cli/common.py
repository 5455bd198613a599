"""The command line's shared vocabulary: each option that several commands take is defined here once.

A command adds the groups it has (`add_output(p, ...)`, `add_shard(p, ...)`, `add_protocol(p)`, ...) and
reads them back with the matching helpers (`protocol_from_args`, `goal_types_from_args`), so one concept has
one flag, one type, one parser and one help text everywhere. What differs between commands (what `--out`
holds, what `--seed` seeds, a default) is an argument of the group, never a second spelling.

Units on the command line: metres and degrees (the library takes radians: the commands convert); success
rates and SPL are printed in percent (the library's records hold fractions).

`Parser` is the parser class of every command: an argument argparse refuses (an unknown option, a value
out of `choices`, a `--shard` that is not I/N) ends the command with the same single `error: ...` line and
exit status 2 as every other expected failure (`cli.main`).
"""
from __future__ import annotations

import argparse
import re

PROG = "python -m floverse_lite"


class UsageError(ValueError):
    """An argument the parser refused; `cli.main` prints it as one `error: ...` line (exit status 2)."""


class Parser(argparse.ArgumentParser):
    """argparse's parser whose refusals raise `UsageError` instead of printing the usage and exiting."""

    def error(self, message: str):
        # argparse says "argument --shard: --shard must be ..."; a message that names its flag itself is kept whole
        m = re.match(r"argument (\S+?): (.*)", message, re.S)
        if m and m.group(2).startswith(m.group(1).split("/")[0]):
            message = m.group(2)
        elif m:
            message = f"{m.group(1)}: {m.group(2)}"
        raise UsageError(f"{message} (see `{self.prog} --help`)")


def shard(text: str) -> tuple[int, int]:
    """The argparse type of `--shard`: "I/N" as (i, n), part i of n (0 <= i < n)."""
    try:
        i, n = (int(v) for v in str(text).split("/"))
    except ValueError:
        i, n = -1, 0
    if not (n >= 1 and 0 <= i < n):
        raise argparse.ArgumentTypeError(f"--shard must be I/N with 0 <= I < N, e.g. 0/2; not {text!r}")
    return i, n


def add_output(p, what: str, required: bool = True, default: str | None = None) -> None:
    """`--out`: the folder the command writes; `what` says what goes in it."""
    tail = " (default %(default)s)" if default is not None else ""
    p.add_argument("--out", required=required, default=default, metavar="OUT", help=f"output folder: {what}{tail}")


def add_overwrite(p) -> None:
    """`--overwrite`: start the folder afresh (a rerun with other settings is otherwise refused)."""
    p.add_argument("--overwrite", action="store_true",
                   help="clear this folder's earlier results first (a rerun that would change them is otherwise "
                        "refused)")


def add_scenes(p, what: str = "folder of scene folders (written by `scenes` or `import`)") -> None:
    """`--scenes`: the folder of scene folders the command reads."""
    p.add_argument("--scenes", required=True, metavar="SCENES", help=what)


def add_dataset(p, writes: str | None = None, required: bool = True, tail: str = "") -> None:
    """`--data`: a dataset folder written by `collect`; `writes` says what the command adds under it, `tail`
    anything more the help should say."""
    tail = (f"; the command adds {writes}" if writes else "") + tail
    p.add_argument("--data", required=required, default=None, metavar="DATA",
                   help=f"dataset folder written by `collect`{tail}")


def add_seed(p, what: str, default: int = 0) -> None:
    """`--seed`: a whole number >= 0; `what` says what it seeds."""
    p.add_argument("--seed", type=int, default=default, help=f"seed of {what} (default %(default)s)")


def add_shard(p, what: str) -> None:
    """`--shard I/N`: this process takes every N-th `what` starting at the I-th (job arrays); parsed by `shard`."""
    p.add_argument("--shard", type=shard, default="0/1", metavar="I/N",
                   help=f"only every N-th {what} starting at the I-th, 0 <= I < N (N processes share one run; "
                        "default %(default)s: all)")


def add_workers(p, what: str = "parallel processes", default: int = 1) -> None:
    """`--workers`: how many processes (or jobs) run at a time."""
    p.add_argument("--workers", type=int, default=default, help=f"{what} (default %(default)s)")


def add_batch(p) -> None:
    """`--batch`: learned agents' episodes run in lock-step, one batched inference for all."""
    p.add_argument("--batch", type=int, default=8,
                   help="learned agents: episodes run in lock-step, one batched inference for all (the same "
                        "records as --batch 1; default %(default)s)")


def add_threads(p) -> None:
    """`--threads`: torch CPU threads per process."""
    p.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads per process (default: torch's own; 1 is fastest on a "
                        "busy machine)")


def add_device(p) -> None:
    """`--device auto|cpu|cuda`: where the networks run (`models.device.resolve_device`); not a setting of a run."""
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"),
                   help="where the planner's networks run: auto (a CUDA GPU when torch sees one, else the CPU), "
                        "cpu or cuda (an error without a GPU); the simulator always runs on the CPU, and the "
                        "records do not depend on it (default %(default)s)")


def add_episodes(p, what: str, default: int | None = None, required: bool = False) -> None:
    """`--episodes-per-scene`: episodes in each scene; `what` says which."""
    tail = "" if required or "%(default)" in what or "default: " in what else " (default %(default)s)"
    p.add_argument("--episodes-per-scene", type=int, default=default, required=required, metavar="N",
                   help=f"{what}{tail}")


def add_goal_types(p, what: str, default: str = "point,object,image") -> None:
    """`--goal-types`: comma-separated goal types (point, object, image); read with `goal_types_from_args`."""
    p.add_argument("--goal-types", default=default, metavar="TYPES",
                   help=f"comma-separated goal types out of point, object, image: {what} (default %(default)s)")


def goal_types_from_args(args) -> tuple[str, ...]:
    """`--goal-types` as a tuple of known goal types (ValueError naming them otherwise)."""
    from .. import validate
    from ..sim.episode import GOAL_TYPES

    return validate.choices("--goal-types", tuple(g.strip() for g in args.goal_types.split(",") if g.strip()),
                            GOAL_TYPES)


def add_resolution(p) -> None:
    """`--resolution`: rendered image width and height."""
    p.add_argument("--resolution", type=int, default=96,
                   help="image width and height, pixels (default %(default)s)")


def add_plan(p) -> None:
    """`--plan kit|paper`: the floor-plan preset (`geometry.floorplan.FloorPlanConfig` or its `paper()`)."""
    p.add_argument("--plan", default="kit", choices=("kit", "paper"),
                   help="floor-plan preset: kit (FloorPlanConfig()) or paper (FloorPlanConfig.paper(), the "
                        "paper's pixel morphology); default %(default)s")


def add_mesh_input(p, what: str) -> None:
    """`--up` and `--objects`: how a user's mesh file is read."""
    p.add_argument("--up", default="auto", choices=("auto", "z", "y", "x"),
                   help=f"up axis of {what}: auto (found from the geometry), z, y (glTF) or x; default %(default)s")
    p.add_argument("--objects", default=None, metavar="JSON",
                   help=f"object list of {what} (JSON: [{{category, aabb_min, aabb_max}} or {{category, center, "
                        "size, yaw}, ...]); default: none")


SAMPLERS = ("ddpm", "ddim", "dpm")   # `models.diffusion.SAMPLERS`, spelled here so the CLI starts without torch


def add_protocol(p, conditions: bool = False) -> None:
    """The §6.1 protocol's options (`evaluation.protocol.ProtocolConfig`); read with `protocol_from_args`.

    Always the sample count, the sampler and its denoising steps, and the step limit; with `conditions`, also
    the evaluation conditions (aggregation, safety, privileged information, pose noise) that label a run.
    """
    from ..evaluation.aggregation import AGGREGATIONS   # numpy only: the CLI starts without torch

    p.add_argument("--samples", type=int, default=None,
                   help="learned agents: trajectories sampled per inference (ProtocolConfig.n_samples; default: "
                        "16, the kit's; the paper's are 30)")
    p.add_argument("--sampler", default=None, choices=SAMPLERS,
                   help="learned agents: the denoising sampler (ProtocolConfig.sampler; default: ddpm, the paper's; "
                        "ddim and dpm sample the same network in fewer steps)")
    p.add_argument("--denoise-steps", type=int, default=None, metavar="K",
                   help="learned agents: reverse denoising steps, 1 to the trained steps (ProtocolConfig."
                        "denoise_steps; default: the sampler's, 5 for ddim and dpm, every trained step (10 for "
                        "the bundled planners) for ddpm)")
    p.add_argument("--max-steps", type=int, default=500,
                   help="T_max: executed 10 cm waypoints per episode, the evaluator's step (ProtocolConfig."
                        "max_steps; not FloVerseEnv's step of 8 waypoints; default %(default)s)")
    if not conditions:
        return
    p.add_argument("--aggregation", default="mean", choices=AGGREGATIONS,
                   help="learned agents: how the samples become one trajectory (default %(default)s)")
    p.add_argument("--no-safety", action="store_true", help="turn the safety mechanism off (labelled)")
    p.add_argument("--oracle-recovery", action="store_true",
                   help="the released code's fallback along the true shortest path after a collision (labelled)")
    p.add_argument("--goal-position-given", action="store_true",
                   help="object/image goals: also give the goal point (labelled in every output)")
    p.add_argument("--pose-noise", type=float, nargs=2, default=(0.0, 0.0), metavar=("M", "DEG"),
                   help="std of the noise on the pose the agent is given: metres per axis, degrees of yaw "
                        "(ProtocolConfig.pose_noise_yaw holds radians; default 0 0)")


def protocol_from_args(args, base=None):
    """The `ProtocolConfig` of `add_protocol`'s options (degrees of yaw noise become radians), applied over
    `base` (default `ProtocolConfig()`); an option that is None (left out, see `settings_from_config_file`)
    keeps the base's value. A `--sampler` given without `--denoise-steps` takes that sampler's steps
    (`protocol.SAMPLER_STEPS`: every trained step for ddpm, 5 for ddim and dpm)."""
    import math
    from dataclasses import replace

    from ..evaluation.protocol import SAMPLER_STEPS, ProtocolConfig

    kw = {"n_samples": args.samples, "max_steps": args.max_steps, "sampler": getattr(args, "sampler", None),
          "denoise_steps": getattr(args, "denoise_steps", None)}
    base = base or ProtocolConfig()
    if kw["sampler"] is not None and kw["denoise_steps"] is None:     # a sampler named alone: its own steps
        base = replace(base, denoise_steps=SAMPLER_STEPS[kw["sampler"]])
    if hasattr(args, "aggregation"):
        noise = args.pose_noise
        kw.update(aggregation=args.aggregation, oracle_recovery=args.oracle_recovery,
                  goal_position_given=args.goal_position_given,
                  safety=None if args.no_safety is None else not args.no_safety,
                  pose_noise_xy=None if noise is None else noise[0],
                  pose_noise_yaw=None if noise is None else math.radians(noise[1]))
    return replace(base, **{k: v for k, v in kw.items() if v is not None})


def add_config_file(p, what: str, settings) -> None:
    """`--config FILE`: a saved configuration (`what` names the file and what the command does with it), whose
    values the options given on the line override; `settings` are the options such a file holds (see
    `settings_from_config_file`). Call it after those options are added."""
    p.add_argument("--config", default=None, metavar="FILE",
                   help=f"{what}; the options given here override them (default: none)")
    settings_from_config_file(p, settings)


def settings_from_config_file(p, settings) -> None:
    """Options of `p` that a saved configuration file (`--config FILE`) can hold: the parser leaves them None
    when they are not given, so that the command can tell an option given (applied over the file) from one
    left out (the file's value, else the config's default). Each one's help states its default in words."""
    for a in p._actions:
        if a.dest in settings and a.default is not None and a.help:
            shown = ",".join(map(str, a.default)) if isinstance(a.default, (list, tuple)) else a.default
            a.help = (a.help.replace("default %(default)s", f"default: {shown}")
                      .replace("%(default)s", f"default: {shown}"))
            if "default: " not in a.help and "(default " in a.help:
                a.help = a.help.replace("(default ", "(default: ", 1)
            elif "default: " not in a.help:
                a.help += f" (default: {'off' if a.default is False else shown or 'none'})"
    p.set_defaults(**dict.fromkeys(settings))
