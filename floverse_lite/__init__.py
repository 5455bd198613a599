"""floverse-lite: a teaching and reproduction kit for FloVerse (CVPR 2026).

Start with `setup_notebook()`, then e.g. `generate_apartment(seed)` or
`load_mesh(path)`; each module's docstring says which paper section it follows.
"""
from .errors import EpisodeError, FloorPlanError, FloverseError, MeshError, PlanningError, SceneError
from .notebook import setup_notebook
from .sceneio import Part, Scene, SceneObject, load_mesh, load_scene, save_scene
from .scenes import ApartmentConfig, generate_apartment

__version__ = "0.1.0"
__all__ = ["ApartmentConfig", "EpisodeError", "FloorPlanError", "FloverseError", "MeshError", "Part",
           "PlanningError", "Scene", "SceneError", "SceneObject", "generate_apartment", "load_mesh",
           "load_scene", "save_scene", "setup_notebook"]
