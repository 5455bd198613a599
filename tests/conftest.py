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
