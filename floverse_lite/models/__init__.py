"""ThreeDiff's networks (paper §5): encoders, goal conditions, the conditional 1-D U-Net, the DDPM
wrapper and the planner policy (§5.1); the depth-based refiner's BEV map, SDF and second diffusion
model (§5.2). Models run on tensors and know nothing of the simulator."""
