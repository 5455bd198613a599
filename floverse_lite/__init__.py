"""floverse-lite: a teaching and reproduction kit for FloVerse (CVPR 2026).

Start with `setup_notebook()`, then e.g. `generate_apartment(seed)` or
`load_mesh(path)`, `floor_plan(scene)`, `navigable_map(scene)`, `plan_path(...)`;
each module's docstring says which paper section it follows. World frame
throughout: metres, Z up, yaw in radians counter-clockwise from +x.

The package is in layers, one sub-package each, in import order; a module
imports only from its own layer or earlier ones:

- `errors`, `fileio`, `validate`, `provenance`: the kit's exceptions, atomic
  file writing, the checks of arguments where they enter the kit, and what
  made a run folder (settings, the agent's fingerprint);
- `geometry`: scenes, floor plans, navigable maps, object goals, A* (§3);
- `sim`: the pybullet simulator, the episode record, the Gymnasium env (§4);
- `data`: expert episodes, dataset collection, training samples (§3.3);
- `models`: ThreeDiff's planner and refiner networks (§5);
- `train`: their training loops (§5.3);
- `evaluation`: the §6 protocol, metrics, classical and learned agents, and
  the studies built on them;
- `plots`, `result_plots`, `samples`, `notebook`: pictures of scenes and of results, the bundled samples,
  notebook setup;
- `experiments`: kit commands as typed settings, and the whole reproduction
  as a graph of jobs with its results page;
- `cli`, `bench`: the command line and benchmarks.

Exported here: the exceptions (`FloverseError` and its kinds `SceneError`,
`MeshError`, `FloorPlanError`, `PlanningError`, `EpisodeError`); scenes
(`Scene`, `Part`, `SceneObject`, `load_scene`, `save_scene`, `load_mesh`,
`generate_apartment` with `ApartmentConfig`); floor plans (`floor_plan`,
`floor_plans`, `estimate_levels`, `FloorPlan`, `FloorPlanConfig`); navigable
maps (`navigable_map`, `NavMap`, `NavMapConfig`); object goals
(`object_goals`, `ObjectGoalConfig`); A* (`plan_path`, `resample_path`); the
episode record (`Episode`); and `setup_notebook`.

The simulator and the dataset are imported from their modules
(`floverse_lite.sim.env`, `floverse_lite.data.dataset`), so that
`import floverse_lite` stays light.
"""
from .errors import EpisodeError, FloorPlanError, FloverseError, MeshError, PlanningError, SceneError
from .geometry.astar import plan_path, resample_path
from .geometry.floorplan import FloorPlan, FloorPlanConfig, estimate_levels, floor_plan, floor_plans
from .geometry.navmap import NavMap, NavMapConfig, navigable_map
from .geometry.objectgoals import ObjectGoalConfig, object_goals
from .geometry.meshfile import load_mesh
from .geometry.sceneio import Part, Scene, SceneObject, load_scene, save_scene
from .geometry.scenes import ApartmentConfig, generate_apartment
from .notebook import setup_notebook
from .sim.episode import Episode

__version__ = "0.1.0"
__all__ = ["ApartmentConfig", "Episode", "EpisodeError", "FloorPlan", "FloorPlanConfig", "FloorPlanError",
           "FloverseError", "MeshError", "NavMap", "NavMapConfig", "ObjectGoalConfig", "Part", "PlanningError",
           "Scene", "SceneError", "SceneObject", "estimate_levels", "floor_plan", "floor_plans",
           "generate_apartment", "load_mesh", "load_scene", "navigable_map", "object_goals", "plan_path",
           "resample_path", "save_scene", "setup_notebook"]
