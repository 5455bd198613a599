"""ThreeDiff's networks (paper §5): encoders, goal conditions, the conditional 1-D U-Net, the DDPM
wrapper and the planner policy. Models run on tensors and know nothing of the simulator."""
