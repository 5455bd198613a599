"""Training the ThreeDiff planner (paper §5.3): samples for the planner, the training loop, DDP."""
