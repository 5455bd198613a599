"""ThreeDiff's networks (paper §5): the planner's encoders and diffusion model, the depth-based refiner.

Modules are imported directly (`from floverse_lite.models.sdf import signed_distance`); they run on torch
tensors and know nothing of pybullet.
"""
