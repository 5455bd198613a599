"""Training (paper §5.3): samples for the planner, the planner's training loop (DDP), the refiner's training."""
