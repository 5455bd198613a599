"""The evaluation layer (paper §6): the protocol, metrics, sample aggregation, classical and learned agents.

Modules, one concept each:
- `agent`       what an agent is given (`Task`) and what it must do (`Agent`: reset, act)
- `protocol`    §6.1 in the simulator: predict, execute the first 10 waypoints, the safety mechanism
- `metrics`     SR and SPL (habitat's definition), 95% intervals, splits by difficulty and category
- `aggregation` how N sampled trajectories become one (mean, one sample, safest by an SDF)
- `occupancy`   obstacles seen in depth, accumulated on a top-down grid (for the A* + depth baseline)
- `baselines`   the classical agents: straight line, A* on the plan, A* on plan + depth, A* on the true map
- `perturb`     robustness: a floor plan shifted, rotated or scaled against the scene
- `learned`     the learned agent: `PlannerPolicy` samples, aggregated, under the protocol
- `runner`      episodes drawn fresh in a folder of scenes, run in parallel, written to disk, resumable
- `sweeps`      robustness curves: one knob of the evaluation varied
- `variants`    the planner variants of the ablations: names, `train` options, goal types, table titles
- `tables`      Markdown tables in the layout of the paper's Tables 2, 3, 4, 6, beside its numbers (`paper_tables`)
- `qualitative` the mean initial trajectories of §6.2's figure
- `development` a variant against the bundled planner on the development apartments (the `develop` command)
"""
