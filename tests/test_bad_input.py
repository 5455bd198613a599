"""Bad input, one row per kind: each gives one clear error (type and a phrase of its message) or works.

`CASES` are the cheap kinds, as (id, action, error type, phrase); the command-line rows also check
that the user sees a single `error:` line, a non-zero exit and no traceback. Kinds that need a
collection on disk (resume integrity, scenes that cannot be used) have a test each below.
"""
import json
import shutil

import numpy as np
import pytest
import trimesh

from floverse_lite.cli import main
from floverse_lite.data.collect import CollectConfig, collect, load_episode_npz, scene_split, scene_splits
from floverse_lite.data.dataset import FloVerseDataset
from floverse_lite.data.episodes import EpisodeConfig
from floverse_lite.errors import EpisodeError, FloorPlanError, MeshError, OutputError, SceneError
from floverse_lite.geometry.floorplan import FloorPlanConfig, floor_plan
from floverse_lite.geometry.navmap import NavMapConfig, navigable_map
from floverse_lite.geometry.meshfile import _UP_ROTATIONS, detect_up, load_mesh
from floverse_lite.geometry.sceneio import load_scene
from floverse_lite.samples import sample_scene_dir
from floverse_lite.sim.simulator import SimConfig

SMALL = "apartment_0003"   # the smallest sample apartment (58.6 m2)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A scratch folder with copies of inputs: a scene folder, a mesh Z-up, Y-up, in cm, a cube, junk files."""
    d = tmp_path_factory.mktemp("bad")
    shutil.copytree(sample_scene_dir(SMALL), d / "scenes" / SMALL)
    scene = load_scene(d / "scenes" / SMALL)
    v, f = scene.arrays()
    trimesh.Trimesh(v, f, process=False).export(d / "z_up.glb")
    trimesh.Trimesh(v @ _UP_ROTATIONS["y"], f, process=False).export(d / "y_up.glb")   # a standard glTF
    trimesh.Trimesh(v * 100.0, f, process=False).export(d / "centimetres.glb")
    trimesh.creation.box((3, 3, 3)).export(d / "cube.glb")
    bad = v.copy()
    bad[5] = np.nan
    trimesh.Trimesh(bad, f, process=False).export(d / "nan.obj")
    (d / "junk.glb").write_text("not a mesh")
    data = (d / "z_up.glb").read_bytes()
    (d / "truncated.glb").write_bytes(data[: len(data) // 3])
    trimesh.PointCloud(v).export(d / "points.ply")
    (d / "a_file").write_text("I am a file")
    (d / "objects_bad.json").write_text("[{")
    (d / "objects_nobox.json").write_text(json.dumps([{"category": "chair"}]))
    for name, edit in (("no_json", lambda p: (p / "scene.json").unlink()),
                       ("bad_json", lambda p: (p / "scene.json").write_text("{ corrupt")),
                       ("no_mesh", lambda p: (p / "mesh.glb").unlink()),
                       ("no_center", lambda p: _edit_json(p, lambda doc: doc["objects"][0].pop("center"))),
                       ("bad_size", lambda p: _edit_json(p, lambda doc: doc["objects"][1].update(size=[1, "x", 2]))),
                       ("bad_level", lambda p: _edit_json(p, lambda doc: doc["objects"][2].update(level=3))),
                       ("bad_part", lambda p: _edit_json(p, lambda doc: doc["parts"][0].update(kind="roof")))):
        p = d / "broken" / name
        shutil.copytree(sample_scene_dir(SMALL), p)
        edit(p)
    ds = d / "ds"
    ds.mkdir()
    (ds / "dataset.json").write_text(json.dumps({"format": "floverse-lite-dataset/1", "splits": {}}))
    (d / "other.json").write_text(json.dumps({"format": "something else"}))
    return d


def _edit_json(folder, change):
    doc = json.loads((folder / "scene.json").read_text())
    change(doc)
    (folder / "scene.json").write_text(json.dumps(doc))


def cli(*argv):
    """Run the command line; returns a callable for the table."""
    return ("cli", [str(a) for a in argv])


def call(f, *args, **kw):
    return ("call", lambda: f(*args, **kw))


def _collect_args(w, *extra):
    return ["collect", "--scenes", w / "scenes", "--episodes-per-scene", 1, "--out", w / "out_cli", *extra]


# (id, action(work) -> ("cli", argv) | ("call", fn), error type (None for the CLI: exit 2), phrase of the message)
CASES = [
    # --- meshes
    ("mesh: missing file", lambda w: call(load_mesh, w / "nowhere.glb"), MeshError, "does not exist"),
    ("mesh: corrupt file", lambda w: call(load_mesh, w / "junk.glb"), MeshError, "could not be read"),
    ("mesh: truncated file", lambda w: call(load_mesh, w / "truncated.glb"), MeshError, "could not be read"),
    ("mesh: no triangles (point cloud)", lambda w: call(load_mesh, w / "points.ply"), MeshError, "no triangles"),
    ("mesh: NaN vertices", lambda w: call(load_mesh, w / "nan.obj", up="z"), MeshError, "NaN"),
    ("mesh: in centimetres, floor plan", lambda w: call(floor_plan, load_mesh(w / "centimetres.glb")),
     FloorPlanError, "is the mesh in metres"),
    ("mesh: corrupt, through the CLI", lambda w: cli("floorplan", w / "junk.glb", "--out", w / "o1"), None,
     "junk.glb could not be read"),
    # --- meshes (new): the up axis, the navigable map's size guard, the object list
    ("mesh: up axis undecidable (a cube)", lambda w: call(load_mesh, w / "cube.glb"), MeshError, "--up y"),
    ("mesh: up axis undecidable, CLI", lambda w: cli("floorplan", w / "cube.glb", "--out", w / "o2"), None,
     "cannot be told from its geometry"),
    ("mesh: bad up argument", lambda w: call(load_mesh, w / "z_up.glb", up="w"), ValueError, "up must be one of"),
    ("mesh: in centimetres, navigable map", lambda w: call(navigable_map, load_mesh(w / "centimetres.glb"),
                                                           level_height=0.0), FloorPlanError, "is the mesh in metres"),
    ("objects: list not JSON", lambda w: call(load_mesh, w / "z_up.glb", objects=w / "objects_bad.json"),
     SceneError, "cannot be read as JSON"),
    ("objects: list missing", lambda w: call(load_mesh, w / "z_up.glb", objects=w / "nowhere.json"),
     SceneError, "cannot be read"),
    ("objects: entry without a box", lambda w: call(load_mesh, w / "z_up.glb", objects=w / "objects_nobox.json"),
     SceneError, "neither aabb_min/aabb_max nor center/size"),
    ("objects: entry with aabb_min only", lambda w: call(load_mesh, w / "z_up.glb",
                                                          objects=[{"category": "bed", "aabb_min": [0, 0, 0]}]),
     SceneError, "object 0 has aabb_min but no aabb_max"),
    ("objects: center of two numbers", lambda w: call(load_mesh, w / "z_up.glb",
                                                      objects=[{"center": [1, 2], "size": [1, 1, 1]}]),
     SceneError, "center must be 3 finite numbers"),
    ("objects: not a list", lambda w: call(load_mesh, w / "z_up.glb", objects=w / "other.json"),
     SceneError, "must be a JSON list"),
    ("cli: --objects given for a scene folder", lambda w: cli("floorplan", w / "scenes" / SMALL, "--out", w / "o0",
                                                              "--objects", w / "objects_nobox.json"), None,
     "apply to a mesh file only"),
    # --- scene folders
    ("scene: folder missing", lambda w: call(load_scene, w / "nowhere"), SceneError, "does not exist"),
    ("scene: no scene.json", lambda w: call(load_scene, w / "broken" / "no_json"), SceneError, "no scene.json"),
    ("scene: corrupt scene.json", lambda w: call(load_scene, w / "broken" / "bad_json"), SceneError,
     "not valid JSON"),
    ("scene: no mesh.glb", lambda w: call(load_scene, w / "broken" / "no_mesh"), SceneError, "no mesh.glb"),
    ("scene: object without center", lambda w: call(load_scene, w / "broken" / "no_center"), SceneError,
     "objects[0] has no 'center'"),
    ("scene: object size not numbers", lambda w: call(load_scene, w / "broken" / "bad_size"), SceneError,
     "objects[1].size must be 3"),
    ("scene: object on a missing level", lambda w: call(load_scene, w / "broken" / "bad_level"), SceneError,
     "objects[2].level is 3"),
    ("scene: unknown part kind", lambda w: call(load_scene, w / "broken" / "bad_part"), SceneError,
     "parts[0].kind is 'roof'"),
    ("scene folder given to floorplan is broken", lambda w: cli("floorplan", w / "broken" / "no_center", "--out",
                                                                w / "o3"), None, "objects[0] has no 'center'"),
    # --- configs checked where they enter (library)
    ("FloorPlanConfig(resolution=0)", lambda w: call(FloorPlanConfig, resolution=0), ValueError,
     "resolution must be greater than 0"),
    ("FloorPlanConfig(resolution=nan)", lambda w: call(FloorPlanConfig, resolution=float("nan")), ValueError,
     "resolution must be a finite number"),
    ("FloorPlanConfig(dilate_iterations=-1)", lambda w: call(FloorPlanConfig, dilate_iterations=-1), ValueError,
     "dilate_iterations must be at least 0"),
    ("NavMapConfig(resolution=0)", lambda w: call(NavMapConfig, resolution=0), ValueError, "resolution must be greater than 0"),
    ("EpisodeConfig(margin=-1)", lambda w: call(EpisodeConfig, margin=-1), ValueError, "margin must be at least 0"),
    ("EpisodeConfig(waypoint_spacing=0)", lambda w: call(EpisodeConfig, waypoint_spacing=0), ValueError,
     "waypoint_spacing must be greater than 0"),
    ("EpisodeConfig(plan_cell not a multiple)", lambda w: call(EpisodeConfig, plan_cell=0.055), ValueError,
     "whole multiple"),
    ("SimConfig(width=0)", lambda w: call(SimConfig, width=0), ValueError, "width must be between 1 and"),
    ("SimConfig(height=-8)", lambda w: call(SimConfig, height=-8), ValueError, "height must be between 1 and"),
    ("CollectConfig(episodes_per_scene=0)", lambda w: call(CollectConfig, episodes_per_scene=0), ValueError,
     "episodes_per_scene must be at least 1"),
    ("CollectConfig(resolution=0)", lambda w: call(CollectConfig, resolution=0), ValueError, "resolution must be"),
    ("CollectConfig(goal_types=())", lambda w: call(CollectConfig, goal_types=()), ValueError, "goal_types is empty"),
    ("CollectConfig(goal_types=pointnav)", lambda w: call(CollectConfig, goal_types=("pointnav",)), ValueError,
     "unknown 'pointnav'"),
    ("CollectConfig(seed=-1)", lambda w: call(CollectConfig, seed=-1), ValueError, "seed must be at least 0"),
    ("CollectConfig(eval_every=0)", lambda w: call(CollectConfig, eval_every=0), ValueError, "eval_every"),
    ("collect: shard 2/2", lambda w: call(collect, w / "scenes", w / "x", shard=(2, 2)), ValueError, "shard"),
    ("collect: workers 0", lambda w: call(collect, w / "scenes", w / "x", workers=0), ValueError, "workers"),
    ("collect: scenes folder missing", lambda w: call(collect, w / "nowhere", w / "x"), EpisodeError,
     "does not exist"),
    ("collect: no scene folders", lambda w: call(collect, w / "broken" / "no_json", w / "x"), EpisodeError,
     "no scene folders"),
    ("collect: --out is a file", lambda w: call(collect, w / "scenes", w / "a_file"), OutputError, "is a file"),
    ("collect: --out holds another dataset.json", lambda w: call(collect, w / "scenes", w / "ds"), EpisodeError,
     "records no settings"),
    # --- the dataset
    ("FloVerseDataset: no dataset.json", lambda w: call(FloVerseDataset, w), EpisodeError, "no dataset.json"),
    ("FloVerseDataset: split='test'", lambda w: call(FloVerseDataset, w / "ds", split="test"), ValueError,
     "split must be 'train', 'eval' or None"),
    ("FloVerseDataset: goal_types=['pointnav']", lambda w: call(FloVerseDataset, w / "ds", goal_types=["pointnav"]),
     ValueError, "unknown 'pointnav'"),
    ("FloVerseDataset: stride=0", lambda w: call(FloVerseDataset, w / "ds", stride=0), ValueError,
     "stride must be at least 1"),
    ("FloVerseDataset: plan_size=0", lambda w: call(FloVerseDataset, w / "ds", plan_size=0), ValueError,
     "plan_size must be between 1"),
    ("episode file: missing", lambda w: call(load_episode_npz, w / "nowhere.npz"), EpisodeError, "does not exist"),
    ("episode file: truncated", lambda w: call(load_episode_npz, w / "truncated.glb"), EpisodeError,
     "truncated or corrupt"),
    # --- the command line: one error line, no traceback
    ("cli: collect --episodes-per-scene 0", lambda w: cli(*_collect_args(w)[:4], 0, "--out", w / "o4"), None,
     "--episodes-per-scene must be at least 1"),
    ("cli: collect --resolution 0", lambda w: cli(*_collect_args(w, "--resolution", 0)), None,
     "--resolution must be between 1 and 4096, not 0"),
    ("cli: collect --resolution -8", lambda w: cli(*_collect_args(w, "--resolution", -8)), None,
     "--resolution must be between 1 and 4096, not -8"),
    ("cli: collect --margin -1", lambda w: cli(*_collect_args(w, "--margin", -1)), None,
     "--margin must be at least 0"),
    ("cli: collect --margin nan", lambda w: cli(*_collect_args(w, "--margin", "nan")), None,
     "--margin must be a finite number"),
    ("cli: collect --goal-types ,", lambda w: cli(*_collect_args(w, "--goal-types", ",")), None,
     "--goal-types is empty"),
    ("cli: collect --goal-types pointnav", lambda w: cli(*_collect_args(w, "--goal-types", "pointnav")), None,
     "unknown 'pointnav'"),
    ("cli: collect --workers 0", lambda w: cli(*_collect_args(w, "--workers", 0)), None, "--workers must be"),
    ("cli: collect --seed -1", lambda w: cli(*_collect_args(w, "--seed", -1)), None, "--seed must be at least 0"),
    ("cli: collect --shard first", lambda w: cli(*_collect_args(w, "--shard", "first")), None,
     "--shard must be I/N with 0 <= I < N, e.g. 0/2"),
    ("cli: collect --shard 3/2", lambda w: cli(*_collect_args(w, "--shard", "3/2")), None,
     "--shard must be I/N with 0 <= I < N, e.g. 0/2"),
    ("cli: collect --out is a file", lambda w: cli("collect", "--scenes", w / "scenes", "--episodes-per-scene", 1,
                                                   "--out", w / "a_file"), None, "is a file"),
    ("cli: scenes --n 0", lambda w: cli("scenes", "--n", 0, "--out", w / "o5"), None, "--n must be at least 1"),
    ("cli: scenes --out is a file", lambda w: cli("scenes", "--n", 1, "--out", w / "a_file"), None, "is a file"),
    ("cli: scenes --out under a file", lambda w: cli("scenes", "--n", 1, "--out", w / "a_file" / "x"), None,
     "which is a file"),
    ("cli: scenes --out not writable", lambda w: cli("scenes", "--n", 1, "--out", "/proc/badinput/out"), None,
     "cannot be made"),
    ("cli: floorplan --out is a file", lambda w: cli("floorplan", w / "z_up.glb", "--out", w / "a_file"), None,
     "is a file"),
    ("cli: floorplan of a missing path", lambda w: cli("floorplan", w / "nowhere.glb", "--out", w / "o6"), None,
     "does not exist"),
    ("cli: demo --seed -3", lambda w: cli("demo", "--seed", -3, "--out", w / "o7"), None, "--seed must be at least 0"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_clear_error(case, work, capsys):
    _, action, error, phrase = case
    kind, what = action(work)
    if kind == "call":
        with pytest.raises(error) as info:
            what()
        assert phrase in str(info.value)
        return
    assert main(what) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert phrase in lines[0] and "Traceback" not in err


def test_debug_shows_the_traceback(work):
    with pytest.raises(MeshError, match="could not be read"):
        main(["floorplan", str(work / "junk.glb"), "--out", str(work / "o8"), "--debug"])


def test_ctrl_c_gives_one_line(work, monkeypatch, capsys):
    import floverse_lite.cli.scenes as scenes_cmd

    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(scenes_cmd, "run", interrupted)
    monkeypatch.setattr(scenes_cmd, "register", _register_with(scenes_cmd, interrupted))
    assert main(["scenes", "--n", "1", "--out", str(work / "o9")]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: interrupted") and "Traceback" not in err


def _register_with(module, func):
    original = module.register

    def register(sub):
        original(sub)
        sub.choices["scenes"].set_defaults(func=func)
    return register


def test_an_unexpected_fault_is_one_line_too(monkeypatch, capsys, work):
    import floverse_lite.cli.scenes as scenes_cmd

    def broken(args):
        raise ZeroDivisionError("division by zero")
    monkeypatch.setattr(scenes_cmd, "register", _register_with(scenes_cmd, broken))
    assert main(["scenes", "--n", "1", "--out", str(work / "o10")]) == 3
    err = capsys.readouterr().err
    assert err.startswith("error: internal error (ZeroDivisionError") and "--debug" in err and "Traceback" not in err


# ----------------------------------------------------------------------------- up axis


def test_up_axis_is_found_for_z_up_y_up_and_the_real_house(work, house_dir, capsys):
    z = load_mesh(work / "z_up.glb")
    y = load_mesh(work / "y_up.glb")
    assert z.meta["up"] == "z" and y.meta["up"] == "y" and "found from the geometry" in y.meta["up_reason"]
    assert np.allclose(y.bounds(), z.bounds(), atol=1e-4)   # turned upright again, not a side view
    # the real house: a GLB, but written Z-up (trimesh reads glTF coordinates as stored)
    for name in ("small_house_visual.glb", "small_house_collision.glb"):
        house = load_mesh(house_dir / name)
        assert house.meta["up"] == "z", name
        v, f = house.arrays()
        assert detect_up(v @ _UP_ROTATIONS["y"], f)[0] == "y"          # the same house written as a standard glTF
    # the Y-up mesh through the command line: one level at the floor, as for the Z-up file (read as Z-up it
    # would give two "levels" at -7 m and -4 m: a side view of the walls)
    for name in ("y_up", "z_up"):
        assert main(["floorplan", str(work / f"{name}.glb"), "--out", str(work / f"plan_{name}")]) == 0
        out = capsys.readouterr().out
        assert f"up axis: {name[0]}" in out and "wrote 1 level(s)" in out
        meta = json.loads((work / f"plan_{name}" / "floorplan_0.json").read_text())
        assert abs(meta["level_height"]) < 0.1


@pytest.mark.parametrize("axis", ["z", "y", "x"])
def test_up_axis_of_generated_apartments_in_any_orientation(apartments, axis):
    for scene in apartments:   # eight one-storey apartments and a two-storey one
        v, f = scene.arrays()
        assert detect_up(v @ _UP_ROTATIONS[axis], f)[0] == axis, scene.name


# ----------------------------------------------------------------------------- collection: resume integrity


TINY = dict(episodes_per_scene=2, resolution=16)


@pytest.fixture(scope="module")
def tiny_dataset(work):
    out = work / "tiny"
    s = collect(work / "scenes", out, CollectConfig(**TINY), progress=False)
    assert s["episodes"] == 2
    return out


def _snapshot(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_rerun_with_other_settings_is_refused_and_changes_nothing(work, tiny_dataset):
    before = _snapshot(tiny_dataset)
    with pytest.raises(EpisodeError, match=r"other settings: config\.resolution: 16 -> 24"):
        collect(work / "scenes", tiny_dataset, CollectConfig(**{**TINY, "resolution": 24}), progress=False)
    with pytest.raises(EpisodeError, match="margin"):
        collect(work / "scenes", tiny_dataset, CollectConfig(**TINY, episode=EpisodeConfig(margin=0.0)),
                progress=False)
    assert _snapshot(tiny_dataset) == before


def test_a_corrupt_episode_file_is_remade_not_skipped(work, tiny_dataset):
    before = _snapshot(tiny_dataset)
    npz = sorted((tiny_dataset / "scenes" / SMALL / "episodes").glob("*.npz"))
    npz[0].write_bytes(npz[0].read_bytes()[:200])                  # truncated
    a = dict(np.load(npz[1], allow_pickle=False))                  # complete, but of another image size
    np.savez(npz[1], **{**a, "rgb": a["rgb"][:, :8, :8], "depth": a["depth"][:, :8, :8]})
    s = collect(work / "scenes", tiny_dataset, CollectConfig(**TINY), progress=False)
    assert s["episodes"] == 2
    assert _snapshot(tiny_dataset) == before                       # remade byte for byte


def test_split_once_written_never_changes_and_new_scenes_get_theirs_by_name(work, tiny_dataset):
    # the rule depends on the name only: the same split whatever the other scenes
    names = [f"apartment_{i:04d}" for i in range(40)]
    alone = {n: scene_split(n, 5) for n in names}
    assert scene_splits(names, 5) == alone and scene_splits(names[:7], 5) == {n: alone[n] for n in names[:7]}
    assert 0 < sum(v == "eval" for v in alone.values()) < 40
    assert scene_split("apartment_0012", 5) == "eval" and scene_split(SMALL, 5) == "train"   # the bundled split
    # a recorded split wins, and is kept even for a scene no longer in the folder
    assert scene_splits(["a", "b"], 5, {"a": "eval", "gone": "eval"}) == {"a": "eval", "b": scene_split("b", 5),
                                                                          "gone": "eval"}
    # on disk: a recorded eval scene stays eval when scenes are added and the run resumed
    out = work / "splits"
    shutil.copytree(tiny_dataset, out)
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["splits"] == {SMALL: "train"}
    meta["splits"][SMALL] = "eval"                                 # as an older rule might have written it
    (out / "dataset.json").write_text(json.dumps(meta))
    scenes = work / "scenes_plus"
    shutil.copytree(work / "scenes", scenes)
    shutil.copytree(sample_scene_dir("apartment_0012"), scenes / "apartment_0012")
    collect(scenes, out, CollectConfig(episodes_per_scene=1, resolution=16), progress=False)
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["splits"] == {SMALL: "eval", "apartment_0012": "eval"}
    eps = [json.loads(line) for line in (out / "scenes" / SMALL / "episodes.jsonl").read_text().splitlines()]
    assert eps and all(e["split"] == "eval" for e in eps)          # its episodes were remade as eval episodes
    assert len(FloVerseDataset(out, "train").episodes) == 0


def test_a_scene_that_cannot_be_used_is_reported_and_skipped(work, monkeypatch):
    import floverse_lite.data.collect as collect_mod

    scenes = work / "mixed"
    shutil.copytree(work / "scenes" / SMALL, scenes / SMALL)
    shutil.copytree(work / "broken" / "no_center", scenes / "no_center")
    shutil.copytree(work / "scenes" / SMALL, scenes / "sim_fails")
    real = collect_mod.Simulator

    class FailingSimulator(real):   # a simulator error (not a kit error) in one scene
        def __init__(self, scene, *a, **kw):
            if scene.name == "sim_fails":
                raise RuntimeError("pybullet: cannot load mesh")
            super().__init__(scene, *a, **kw)
    monkeypatch.setattr(collect_mod, "Simulator", FailingSimulator)
    _edit_json(scenes / "sim_fails", lambda doc: doc.update(name="sim_fails"))
    out = work / "mixed_out"
    s = collect(scenes, out, CollectConfig(episodes_per_scene=1, resolution=16), progress=False)
    assert s["episodes"] == 1 and len(s["errors"]) == 2
    rep = json.loads((out / "scenes" / "no_center" / "report.json").read_text())
    assert "objects[0] has no 'center'" in rep["error"]
    rep = json.loads((out / "scenes" / "sim_fails" / "report.json").read_text())
    assert "RuntimeError: pybullet: cannot load mesh" in rep["error"]
    # a rerun retries the failed scenes (here: fails the same way) and skips the finished one
    s = collect(scenes, out, CollectConfig(episodes_per_scene=1, resolution=16), progress=False)
    assert s["episodes"] == 1 and len(s["errors"]) == 2


# ----------------------------------------------------------------------------- the environment's maps


def test_env_refuses_maps_of_another_scene_or_level():
    from floverse_lite.samples import sample_scene_dir as sd
    from floverse_lite.sim.env import FloVerseEnv

    mine, other = load_scene(sd(SMALL)), load_scene(sd("apartment_0004"))
    plan, nav = floor_plan(other, 0), navigable_map(other, 0)
    with pytest.raises(FloorPlanError, match="does not belong to scene 'apartment_0003' level 0"):
        FloVerseEnv(mine, floor_plan=plan, navmap=nav)
    two = load_scene(sd("apartment_0002_2storey"))
    nav1 = navigable_map(two, 1)
    nav1.level = 0   # a level-1 map passed as level 0
    with pytest.raises(FloorPlanError, match="is of a floor at z ="):
        FloVerseEnv(two, level=0, floor_plan=floor_plan(two, 0), navmap=nav1)


def test_ctrl_c_during_a_parallel_collection_is_one_line_and_resumable(tmp_path):
    """A real SIGINT to the process group (as Ctrl-C in a terminal): one error line, status 130, no worker tracebacks."""
    import os
    import signal
    import subprocess
    import sys
    import time

    scenes = tmp_path / "scenes"
    for name in (SMALL, "apartment_0012"):
        shutil.copytree(sample_scene_dir(name), scenes / name)
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "floverse_lite", "collect", "--scenes", str(scenes), "--episodes-per-scene", "2",
           "--out", str(out), "--resolution", "16", "--workers", "2"]

    def default_sigint():   # a shell's background job would inherit SIGINT ignored
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.setpgrp()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, preexec_fn=default_sigint)
    deadline = time.time() + 90
    while time.time() < deadline and not list(out.glob("scenes/*/episodes/*.npz")):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=90)
    lines = [line for line in err.decode().replace("\r", "\n").splitlines()
             if line.strip() and not line.startswith("scenes:")]
    assert proc.returncode == 130, err
    assert lines == ["error: interrupted (Ctrl-C); files written so far are complete, rerun the same command to "
                     "go on"], err
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert len(FloVerseDataset(out, split=None).episodes) == 4


def test_a_lost_dataset_json_does_not_lose_the_splits(work, tiny_dataset):
    out = work / "lost"
    shutil.copytree(tiny_dataset, out)
    rep = json.loads((out / "scenes" / SMALL / "report.json").read_text())
    rep["summary"]["split"] = "eval"                               # as if it had been collected as eval
    (out / "scenes" / SMALL / "report.json").write_text(json.dumps(rep))
    (out / "dataset.json").unlink()
    collect(work / "scenes", out, CollectConfig(**TINY), progress=False)
    assert json.loads((out / "dataset.json").read_text())["splits"] == {SMALL: "eval"}
