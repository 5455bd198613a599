"""Training (paper §5.3): the planner, then planner and refiner jointly; checkpoints that resume."""
