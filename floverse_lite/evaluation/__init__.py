"""Layer 6, evaluation (paper §6): the protocol, metrics, sample aggregation, classical and learned agents,
and the studies built on them.

Modules, one concept each. The evaluator:
- `agent`       what an agent is given (`Task`) and what it must do (`Agent`: reset, act, act_batch)
- `episodes`    one episode set-up for every closed loop: draw, check in the simulator, redraw, the `Task`
- `protocol`    §6.1 in the simulator: predict, execute the first 10 waypoints, the safety mechanism
- `metrics`     SR and SPL (habitat's definition), 95% intervals, splits by difficulty and category
- `aggregation` how N sampled trajectories become one (mean, one sample, safest by an SDF, seen)
- `occupancy`   obstacles and free floor seen in depth, on a top-down grid; the plan's walls on that grid
- `baselines`   the classical agents: straight line, A* on the plan, A* on plan + depth, A* on the true map
- `explorer`    the classical search agents for every goal type: rooms of the plan visited, depth trusted or not
- `planrooms`   rooms read off a floor plan, and the order an explorer visits them in
- `imagematch`  ORB features of the goal image matched to a view, and the goal camera's pose from depth
- `perturb`     robustness: a floor plan shifted, rotated or scaled against the scene
- `learned`     the learned agent: `PlannerPolicy` samples, aggregated, under the protocol
- `lockstep`    a job's episodes one at a time, or B learned episodes stepped together in one batched inference
- `sequences`   episodes of K goals in one apartment (GOAT-Bench's setting): drawn, run with memory, scored
- `runner`      episodes drawn fresh in a folder of scenes, run in parallel, written to disk, resumable
- `rescore`     recorded evaluations scored again with the kit's SPL, without running an agent
The studies built on it:
- `sweeps`      robustness curves: one knob of the evaluation varied
- `variants`    the planner variants and recipes of the ablations as typed configs: names, goal types, titles
- `tables`      Markdown tables in the layout of the paper's Tables 2 to 7, beside its numbers (`paper_tables`)
- `qualitative` the mean initial trajectories of §6.2's figure
- `refinement`  the refiner on the planner's own plans, frame by frame (§5.2, notebook 08)
- `dagger`      on-policy data: the planner's own closed-loop states, labelled by the A* expert
- `conditions`  the conditions a planner's U-Net meets in closed loop, recorded to distil it (`train.distill`)
- `development` a variant against the bundled planner on the development apartments (the `develop` command)
"""
