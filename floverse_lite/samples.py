"""Where the bundled samples are: `data_samples/` beside the package in a checkout."""
from __future__ import annotations

from pathlib import Path

from .errors import SceneError

SAMPLES_DIR = Path(__file__).resolve().parents[1] / "data_samples"
SAMPLE_SCENES = SAMPLES_DIR / "scenes"
THREEDIFF_CHECKPOINT = SAMPLES_DIR / "threediff.pt"           # the bundled ThreeDiff: one planner for all goals (no refiner)
THREEDIFF_WO_F_CHECKPOINT = SAMPLES_DIR / "threediff_wo_f.pt"  # the same recipe without a floor plan (w/o F)
THREEDIFF_2STEP_CHECKPOINT = SAMPLES_DIR / "threediff_2step.pt"  # a student of ThreeDiff sampling in 2 DDIM steps (`distill`)
REFINER_CHECKPOINT = SAMPLES_DIR / "checkpoints" / "refiner.pt"  # the bundled refiner (trained on stand-in coarse plans)
# the paper's refiner trained behind the frozen bundled ThreeDiff, on its own plans (`train-refiner --planner`)
THREEDIFF_REFINER_CHECKPOINT = SAMPLES_DIR / "checkpoints" / "threediff_refiner.pt"
REAL_HOUSE = SAMPLES_DIR / "real_house"    # the AWS RoboMaker small house (MIT-0), see its README


def sample_scene_names() -> list[str]:
    """Names of the bundled sample scene folders, sorted."""
    return sorted(p.name for p in SAMPLE_SCENES.iterdir() if (p / "scene.json").is_file()) \
        if SAMPLE_SCENES.is_dir() else []


def sample_scene_dir(name: str) -> Path:
    """The folder of a bundled sample scene, e.g. `sample_scene_dir("apartment_0003")`."""
    p = SAMPLE_SCENES / name
    if not (p / "scene.json").is_file():
        raise SceneError(f"no sample scene {name!r} in {SAMPLE_SCENES}; available: {sample_scene_names()}")
    return p


def load_sample_scene(name: str):
    """Load a bundled sample scene (a `floverse_lite.geometry.sceneio.Scene`)."""
    from .geometry.sceneio import load_scene

    return load_scene(sample_scene_dir(name))


def real_house_available() -> bool:
    """True when the bundled real house (data_samples/real_house) is there (it ships with the kit)."""
    return (REAL_HOUSE / "small_house_visual.glb").is_file()


def load_real_house(visual: bool = True):
    """The bundled real house as a Scene with its object list (85 parts, no levels: they are estimated).

    visual: the 145,844-face visual mesh (True) or the 4,131-face collision mesh (False).
    Raises SceneError when the files are missing (a checkout without data_samples/).
    """
    glb = REAL_HOUSE / ("small_house_visual.glb" if visual else "small_house_collision.glb")
    if not glb.is_file():
        raise SceneError(f"the real house {glb} is missing; it ships in data_samples/real_house of the kit")
    from .geometry.meshfile import load_mesh

    return load_mesh(glb, objects=REAL_HOUSE / "small_house_objects.json")
