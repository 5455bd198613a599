"""Layer 5, training (paper §5.3): samples for the planner, the planner's training loop, the refiner's training.

- `samples`: `PlannerSamples`, the training samples prepared once from a collected dataset, in memory;
- `stage`: one training stage, the loop every trainer runs (steps, clipping, EMA, checkpoints, log rows);
- `trainer`: `TrainConfig` and `train`, the planner's loop (AdamW, cosine schedule, resume, DDP), then the joint stage;
- `joint`: the joint stage, planner and refiner trained together on the same batch;
- `refiner`: the depth-based refiner trained alone, and measurements of what it does;
- `own_plans`: the refiner trained behind a frozen planner, on the plans that planner draws;
- `distill`: a few-step student of a trained planner, its U-Net matched to the teacher's DDIM steps;
- `roomguess`: the room-type guesser of image goals fitted on a dataset's image episodes (`image_rooms`).
"""
