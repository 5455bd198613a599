"""The studies built on the evaluator: the whole reproduction as data, jobs and a results page.

Modules, one concept each:
- `commands`     a kit command as typed settings (`TrainRun`, `EvalRun`) and the command line made from them
                 (`train_argv`, `evaluate_argv`; every option's spelling in `FLAGS`)
- `configs`      the resolved configuration a run folder holds (train's and evaluate's run.json, collect's
                 dataset.json, dagger's dagger_<K>.json, develop's develop_train.json), read back into the
                 config dataclasses
- `jobs`         a pipeline as a graph of commands, run `workers` at a time, resumable, timed per stage
- `reproduction` the job graph of `reproduce` (`full_jobs`, `quick_jobs`), built from `ReproduceConfig`, the
                 recipe and the variants (`evaluation.variants`)
- `results`      the results page of a reproduction (results.md, sweeps.png) from its records
- `samplers`     the sampler grid: settings of denoising steps and samples as `evaluate` runs on the same
                 episodes, paired with the paper's preset
- `frontpage`    the generated sections of the README and docs/ (the headline, what reproduces) from the
                 bundled records

The variants and recipes themselves, and the tables, are in `evaluation` (`variants`, `tables`).
"""
