"""floverse-lite: a teaching and reproduction kit for FloVerse (CVPR 2026).

Start with `setup_notebook()`, then e.g. `generate_apartment(seed)` or
`load_mesh(path)`, `floor_plan(scene)`, `navigable_map(scene)`; each module's
docstring says which paper section it follows. The simulator
(`floverse_lite.sim`, `floverse_lite.env`) and the dataset
(`floverse_lite.collect`, `floverse_lite.dataset`) are imported from their
modules, so that `import floverse_lite` stays light.
"""
from .astar import plan_path, resample_path
from .episode import Episode
from .errors import EpisodeError, FloorPlanError, FloverseError, MeshError, PlanningError, SceneError
from .floorplan import FloorPlan, FloorPlanConfig, estimate_levels, floor_plan, floor_plans
from .navmap import NavMap, NavMapConfig, navigable_map
from .notebook import setup_notebook
from .objectgoals import ObjectGoalConfig, object_goals
from .sceneio import Part, Scene, SceneObject, load_mesh, load_scene, save_scene
from .scenes import ApartmentConfig, generate_apartment

__version__ = "0.1.0"
__all__ = ["ApartmentConfig", "Episode", "EpisodeError", "FloorPlan", "FloorPlanConfig", "FloorPlanError",
           "FloverseError", "MeshError", "NavMap", "NavMapConfig", "ObjectGoalConfig", "Part", "PlanningError",
           "Scene", "SceneError", "SceneObject", "estimate_levels", "floor_plan", "floor_plans",
           "generate_apartment", "load_mesh", "load_scene", "navigable_map", "object_goals", "plan_path",
           "resample_path", "save_scene", "setup_notebook"]
