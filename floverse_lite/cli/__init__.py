"""The command line: `python -m floverse_lite COMMAND ...` (see `--help`).

Commands, one module each in this package:
- demo        the main job on the bundled samples: writes pictures to outputs/
- scenes      generate procedural apartments as scene folders
- floorplan   floor plans, navigable maps and object goals of a scene or mesh
- collect     expert episodes and RGB-D for a folder of scenes (the dataset)
- evaluate    run an agent under the §6.1 protocol in a folder of scenes (SR, SPL, episodes)
- reproduce   the whole pipeline to the paper-style tables (resumable; --quick on the samples)

A command module has `register(subparsers)`, which adds its parser and sets
`func` to the function that runs it.
"""
from __future__ import annotations

import argparse
import sys

from ..errors import FloverseError
from . import collect, demo, evaluate, floorplan, reproduce, scenes

COMMANDS = (demo, scenes, floorplan, collect, evaluate, reproduce)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m floverse_lite", description=__doc__.split("\n\nA command")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except FloverseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
