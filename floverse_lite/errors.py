"""The kit's exception family: catch `FloverseError` to catch them all.

Every error names the input, what is wrong with it and what to do about it.
"""


class FloverseError(Exception):
    """Base class of every error the kit raises on purpose."""


class SceneError(FloverseError):
    """A scene folder or scene.json is missing, corrupt or inconsistent."""


class MeshError(FloverseError):
    """A mesh file cannot be read, is not a mesh, is empty or has bad values."""


class FloorPlanError(FloverseError):
    """A floor plan or navigable map cannot be built or read."""


class PlanningError(FloverseError):
    """A path cannot be planned (start or goal off the map or in an obstacle)."""


class EpisodeError(FloverseError):
    """An episode or a dataset file is missing, corrupt or cannot be made."""


class OutputError(FloverseError):
    """An output path cannot be written (it is a file, or not writable)."""
