"""Layer 4, models: ThreeDiff's networks (paper §5). Models run on tensors and arrays in the agent frame
and know nothing of the simulator.

The planner (§5.1):
- `encoders`: image encoders, the paper's EfficientNet-B0 and the kit's small CNN;
- `labels`: frozen label embeddings of object categories (T(label));
- `goals`: goal conditions with a one-hot modality mask;
- `planviews`: what the planner is given of the floor plan (global, egocentric, route views);
- `inputs`: the planner's inputs from a frame, a pose, a history and a goal (one builder for training and inference);
- `unet`: the conditional 1-D U-Net that predicts a trajectory's noise;
- `diffusion`: DDPM over trajectories, and the one place actions are normalised;
- `planner`: `PlannerConfig` and `ThreeDiffPlanner`, the conditions and the trajectory diffusion;
- `policy`: `PlannerPolicy`, a trained planner that the evaluator drives, B episodes per call;
- `rowwise`: layers computed row by row, so that an episode's numbers do not depend on its batch mates;
- `roomguess`: the room type an image goal's view shows, the rooms channel of image goals (the kit's).
The depth-based refiner (§5.2):
- `bev`: depth image -> bird's-eye-view occupancy in front of the agent;
- `sdf`: the BEV map's signed distance field, its read-out at waypoints, the collision loss, f_SDF;
- `refiner`: `RefinerConfig` and `TrajectoryRefiner`, the second conditional diffusion model;
- `memory`: the episode's depth memory, every obstacle seen so far, as the kit's variant of the refiner's map.
And:
- `checkpoint`: every checkpoint of the kit, planner or refiner: one file format, one tag, one error type;
- `device`: the torch device the networks run on (`resolve_device`: auto, cpu, cuda).
"""
