"""Test fixtures: generated apartments (cached per session) and the bundled real house."""
import pytest

from floverse_lite.geometry.scenes import ApartmentConfig, generate_apartment
from floverse_lite.samples import REAL_HOUSE as HOUSE


@pytest.fixture(scope="session")
def apartments():
    """Eight one-storey apartments and one two-storey one."""
    out = [generate_apartment(s) for s in range(8)]
    out.append(generate_apartment(100, ApartmentConfig(storeys=2)))
    return out


@pytest.fixture(scope="session")
def house_dir():
    """data_samples/real_house: it ships with the kit, so a missing file is a failure, not a skip."""
    assert (HOUSE / "small_house_visual.glb").is_file(), f"the bundled real house is missing from {HOUSE}"
    return HOUSE


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """Two sample scenes collected with 3 episodes each (one per goal type) at 32 x 32 pixels."""
    import shutil

    from floverse_lite.data.collect import CollectConfig, collect
    from floverse_lite.samples import sample_scene_dir

    root = tmp_path_factory.mktemp("dataset")
    scenes = root / "scenes_in"
    for name in ("apartment_0003", "apartment_0012"):   # 0012 is eval by its name (collect.scene_split)
        shutil.copytree(sample_scene_dir(name), scenes / name)
    out = root / "ds"
    summary = collect(scenes, out, CollectConfig(episodes_per_scene=3, resolution=32), progress=False)
    return scenes, out, summary


@pytest.fixture(scope="session")
def cut_bundled_dataset():
    """The function below: tests that write beside a dataset (recovery, DAgger) call it on their tmp folder."""
    return _cut_bundled_dataset


def _cut_bundled_dataset(root, train_scene: str = "apartment_0003", eval_scene: str = "apartment_0012"):
    """A copy of the bundled dataset at `root` cut to one train scene and one eval scene (its dataset.json
    says so); returns `root`. Used by the recovery and DAgger tests, which write beside a dataset."""
    import json
    import shutil

    from floverse_lite.samples import SAMPLES_DIR

    src = SAMPLES_DIR / "dataset"
    meta = json.loads((src / "dataset.json").read_text())
    meta["splits"] = {train_scene: "train", eval_scene: "eval"}
    (root / "scenes").mkdir(parents=True)
    (root / "dataset.json").write_text(json.dumps(meta))
    for name in meta["splits"]:
        shutil.copytree(src / "scenes" / name, root / "scenes" / name)
    return root
