"""The command line speaks one vocabulary: every option has help, one concept has one flag in every command,
`--shard` is parsed once, `--out` is always the folder a command writes."""
import argparse

import pytest

from floverse_lite.cli import build_parser, main
from floverse_lite.cli.common import UsageError, shard


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


COMMANDS = _commands()


def _options(parser) -> list[argparse.Action]:
    return [a for a in parser._actions if a.option_strings and not isinstance(a, argparse._HelpAction)]


def _flag(action) -> str:
    return max(action.option_strings, key=len)


# one flag per concept; the spellings on the right are refused everywhere
CONCEPTS = {
    "--samples": ("--n-samples", "--num-samples", "--n_samples"),          # ProtocolConfig.n_samples
    "--contact-share": ("--contact-fraction", "--contact_share"),
    "--plan": ("--paper", "--plan-preset"),                                 # the floor-plan preset kit | paper
    "--size": ("--model-size",),                                            # train's model size lite | paper
    "--out": ("--output", "--out-dir", "--output-dir"),
    "--episodes-per-scene": ("--episodes-per-apartment", "--per-scene"),
    "--max-steps": ("--steps-max", "--t-max"),
    "--workers": ("--jobs", "--processes"),
}


def test_commands_are_all_found():
    assert {"collect", "dagger", "demo", "develop", "evaluate", "floorplan", "import", "recovery", "reproduce",
            "scenes", "train", "train-refiner"} <= set(COMMANDS)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_option_has_help_with_its_default(name):
    for a in _options(COMMANDS[name]):
        assert a.help and len(a.help) > 10, (name, _flag(a))
        if a.required or isinstance(a, argparse._StoreTrueAction):
            continue
        if a.default is None or isinstance(a.default, (list, tuple)):
            assert "default: " in a.help or "default 0 0" in a.help, (name, _flag(a), a.help)   # said in words
        else:
            assert "%(default)s" in a.help, (name, _flag(a), a.help)    # the default as argparse holds it


def test_one_concept_has_one_flag_and_one_definition():
    seen: dict[str, list] = {}
    for name, parser in COMMANDS.items():
        flags = {_flag(a) for a in _options(parser)}
        for flag, others in CONCEPTS.items():
            assert not flags & set(others), (name, flags & set(others), f"spell it {flag}")
        for a in _options(parser):
            seen.setdefault(a.dest, []).append((name, a))
    for dest, uses in seen.items():
        # a destination has one flag, and a flag the same type, choices, arity and kind in every command
        assert len({_flag(a) for _, a in uses}) == 1, (dest, [(n, _flag(a)) for n, a in uses])
        kinds = {(a.type, tuple(a.choices or ()), a.nargs, type(a)) for _, a in uses}
        assert len(kinds) == 1, (dest, [(n, a.type, a.choices, a.nargs) for n, a in uses])
    # train's model size is not --config (left for a saved run configuration file)
    assert not any(_flag(a) == "--config" and a.choices for p in COMMANDS.values() for a in _options(p))
    assert {a.dest: a for a in _options(COMMANDS["train"])}["size"].choices == ("lite", "paper")


def test_the_sample_count_names_the_library_field_and_seeds_say_what_they_seed():
    for name, parser in COMMANDS.items():
        for a in _options(parser):
            if _flag(a) == "--samples":
                assert "ProtocolConfig.n_samples" in a.help, name
            if _flag(a).endswith("seed"):
                assert a.help.startswith("seed of "), (name, a.help)


@pytest.mark.parametrize("name, flag, unit", [("evaluate", "--plan-rotate", "degrees"),
                                              ("evaluate", "--pose-noise", "degrees"),
                                              ("evaluate", "--plan-shift", "metres"),
                                              ("recovery", "--yaw-range", "degrees"),
                                              ("recovery", "--position-sigma", "metres"),
                                              ("recovery", "--contact-share", "fraction"),
                                              ("dagger", "--contact-share", "fraction"),
                                              ("collect", "--margin", "metres"),
                                              ("evaluate", "--resolution", "pixels")])
def test_units_are_in_the_help(name, flag, unit):
    helps = {_flag(a): a.help for a in _options(COMMANDS[name])}
    assert unit in helps[flag]


def test_evaluate_says_it_prints_percent():
    assert "percent" in COMMANDS["evaluate"].description


def test_shard_is_one_parser_with_one_error():
    assert shard("0/1") == (0, 1) and shard("1/2") == (1, 2) and shard(" 3/4") == (3, 4)
    have = [n for n, p in COMMANDS.items() if any(_flag(a) == "--shard" for a in _options(p))]
    assert set(have) == {"collect", "dagger", "evaluate"}
    for name in have:
        parser = COMMANDS[name]
        action = next(a for a in _options(parser) if _flag(a) == "--shard")
        assert action.type is shard
        required = [x for a in _options(parser) if a.required for x in (_flag(a), "1" if a.type is int else "x")]
        assert parser.parse_args(required).shard == (0, 1)
        assert parser.parse_args(required + ["--shard", "1/3"]).shard == (1, 3)
        for bad in ("3/2", "2/2", "-1/2", "0/0", "abc", "1", "0/1/2", "a/b", ""):
            with pytest.raises(UsageError) as info:
                parser.parse_args(required + [f"--shard={bad}"])
            assert str(info.value).startswith(f"--shard must be I/N with 0 <= I < N, e.g. 0/2; not {bad!r}"), bad


@pytest.mark.parametrize("argv, says", [(["scenes", "--n", "1", "--out", "o", "--storeys", "3"], "--storeys: invalid"),
                                        (["dagger", "--data", "d", "--scenes", "s", "--checkpoint", "c", "--round",
                                          "1", "--shard", "1/1"], "--shard must be I/N"),
                                        (["train", "--data", "d", "--out", "o", "--size", "huge"],
                                         "--size: invalid choice: 'huge' (choose from 'lite', 'paper')"),
                                        (["floorplan", "p", "--out", "o", "--paper"], "unrecognized arguments")])
def test_a_refused_argument_is_one_error_line_with_status_2(argv, says, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], captured.err
    assert "--help" in lines[0] and not list(tmp_path.iterdir())       # refused before anything was written


def test_out_is_always_a_folder():
    without = set()
    for name, parser in COMMANDS.items():
        out = [a for a in _options(parser) if _flag(a) == "--out"]
        if not out:
            without.add(name)
            continue
        assert len(out) == 1 and out[0].metavar == "OUT" and out[0].help.startswith("output folder: "), name
    assert without == {"recovery", "dagger"}          # they add to the dataset given as --data (the test below)
    assert "refiner.pt" in {a.dest: a for a in _options(COMMANDS["train-refiner"])}["out"].help


def test_train_refiner_writes_its_checkpoint_in_out(tmp_path, monkeypatch, capsys):
    import floverse_lite.train.refiner as refiner

    calls = []

    def fake_train(root, out, **kw):
        calls.append((root, out, kw))
        return out

    monkeypatch.setattr(refiner, "train_refiner", fake_train)
    assert main(["train-refiner", "--data", "ds", "--out", str(tmp_path / "run"), "--steps", "3"]) == 0
    (root, out, kw), = calls
    assert out == tmp_path / "run" / "refiner.pt" and (tmp_path / "run").is_dir() and kw["steps"] == 3
    assert f"wrote {out}" in capsys.readouterr().out


def test_recovery_and_dagger_say_what_they_add_under_data():
    helps = {n: {a.dest: a.help for a in _options(COMMANDS[n])}["data"] for n in ("recovery", "dagger")}
    assert "DATA/scenes/<scene>/recovery/" in helps["recovery"] and "train --recovery" in helps["recovery"]
    assert "DATA/scenes/<scene>/dagger_<K>/" in helps["dagger"] and "train --dagger K" in helps["dagger"]
    assert all(h.startswith("dataset folder written by `collect`; the command adds ") for h in helps.values())


def test_the_readmes_command_lines_use_these_names():
    """Every `python -m floverse_lite COMMAND ...` line of a code block in the READMEs and docs/ parses (lines
    with placeholders, [optional] parts, shell variables or continuations are left out)."""
    import re
    import shlex
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    parsed = 0
    for readme in (root / "README.md", *sorted((root / "docs").glob("*.md")), root / "data_samples" / "README.md"):
        in_block = False
        for line in readme.read_text().splitlines():
            if line.startswith("```"):
                in_block = not in_block
                continue
            m = re.search(r"python -m floverse_lite (\w.*)", line) if in_block else None
            if not m or any(c in line for c in "[$\\"):
                continue
            argv = shlex.split(re.split(r"\s+#", m.group(1))[0])
            build_parser().parse_args(argv)                   # UsageError naming the option that is gone
            parsed += 1
    assert parsed >= 20


def test_evaluate_names_every_classical_agent_in_its_help():
    from floverse_lite.evaluation.baselines import BASELINES

    help_ = next(a.help for a in _options(COMMANDS["evaluate"]) if _flag(a) == "--agent")
    assert all(name in help_ for name in BASELINES), [n for n in BASELINES if n not in help_]
    assert "privileged detector" in help_ and "explorer" in BASELINES and "astar-plan-depth-trust" in BASELINES
