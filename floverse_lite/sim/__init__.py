"""Layer 2, simulation (paper §4): the pybullet renderer, the episode record, the Gymnasium env.

- `simulator`: `Simulator` and `SimConfig` (RGB-D and segmentation, collisions);
  `meshsplit`: large meshes cut into pieces pybullet accepts;
- `episode`: `Episode`, one navigation task (start, goal, success positions);
- `env`: `FloVerseEnv`, the task as a Gymnasium environment (waypoint actions,
  collisions, success rule, SPL).

Import from the modules (`from floverse_lite.sim.simulator import Simulator`):
this package's own import stays free of pybullet.
"""
