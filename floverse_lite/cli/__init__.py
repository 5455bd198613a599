"""The command line: `python -m floverse_lite COMMAND ...` (see `--help`).

Commands, one module each in this package:
- demo        the main job on the bundled samples: writes pictures to outputs/
- scenes      generate procedural apartments as scene folders
- floorplan   floor plans, navigable maps and object goals of a scene or mesh
- collect     expert episodes and RGB-D for a folder of scenes (the dataset)
- import      a user's mesh file as a kit scene folder (bring your own building)
- recovery    add recovery samples (perturbed poses, re-planned targets) to a dataset
- dagger      one DAgger round: the planner's closed-loop states in the train split, labelled by the expert
- train       train the ThreeDiff planner on a collected dataset
- train-refiner  the depth-based refiner alone, on stand-in coarse plans
- distill     a few-step student of a planner (its U-Net reaches in K DDIM steps where the teacher's 10 do)
- develop     train a variant and compare it with the bundled planner on the development apartments
- evaluate    run an agent under the §6.1 protocol in a folder of scenes (SR, SPL, episodes)
- reproduce   the whole pipeline to the paper-style tables (resumable; --quick on the samples)

Beside them, `common`: the options several commands share, each defined once.

A command module has `register(subparsers)`, which adds its parser and sets
`func` to the function that runs it (`importmesh` is the `import` command's,
`train_refiner` the `train-refiner` command's). An option that several commands take is
defined once, in `common.py` (`add_output`, `add_shard`, `add_protocol`, ...),
and every command that has it adds it from there: one flag, one parser and one
help text per concept. The command line speaks metres and degrees, and prints
success rates and SPL in percent.

Errors: every expected failure (a kit error, a bad argument, an option the
parser refuses, a file that cannot be read or written, Ctrl-C) ends the command with one `error: ...`
line on stderr and exit status 2 (130 for Ctrl-C), never a traceback;
`--debug` (anywhere on the line) shows the traceback instead.
"""
from __future__ import annotations

import argparse
import sys

from ..errors import FloverseError
from .common import PROG, Parser
from . import (collect, dagger, demo, develop, distill, evaluate, floorplan, importmesh, recovery, reproduce, scenes,
               train, train_refiner)

COMMANDS = (demo, scenes, floorplan, collect, importmesh, recovery, dagger, train, train_refiner, distill, develop,
            evaluate, reproduce)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command (`common.Parser`: a refused argument raises `common.UsageError`)."""
    parser = Parser(prog=PROG, description=__doc__.split("\n\nA command")[0],
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv        # accepted after the command too: `collect ... --debug`
    argv = [a for a in argv if a != "--debug"]
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        if debug:
            raise
        print("error: interrupted (Ctrl-C); files written so far are complete, rerun the same command to "
              "go on", file=sys.stderr)
        return 130
    except (FloverseError, ValueError, OSError, MemoryError) as e:
        if debug:
            raise
        print(f"error: {error_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:   # a fault of the kit, not of the input: still one line, with how to report it
        if debug:
            raise
        print(f"error: internal error ({type(e).__name__}: {' '.join(str(e).split())}); rerun with --debug "
              "and report the traceback", file=sys.stderr)
        return 3


def error_line(e: BaseException) -> str:
    """One line for the user: the kit's own message, or what failed with which file for an OSError."""
    if isinstance(e, OSError) and not isinstance(e, FloverseError):
        where = f" {e.filename}" if e.filename else ""
        what = e.strerror or str(e)
        return f"cannot use{where}: {what} ({type(e).__name__}); check the path and its permissions"
    if isinstance(e, MemoryError):
        return "out of memory; is the mesh in metres? try a coarser resolution or a smaller input"
    return " ".join(str(e).split()) or type(e).__name__
