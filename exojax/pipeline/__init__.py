"""The user-facing pipeline: run folders and the `exojax train`, `export` and `sweep` commands.

- `runs`: run-folder layout, creation rules (never overwrite), locking, run.json, CSV files.
- `metrics`: the metrics.csv columns and progress lines.
- `training_attempt`: one training attempt in a folder (a run, or a sweep's members at once): start or
  resume, the host loop's metrics rows, progress and checkpoints, run.json's status and `attempts`.
- `run_folder_train`: one run folder's training (a training attempt, then the export).
- `policy_io`: the run's policy export (manifest fields from the env), comparison, restore.
- `train`, `export`, `sweep`, `ensemble`: the CLI subcommand modules (jax imported inside `run`).
- `process_setup`: the training commands' process setup (device check, compile cache, SIGTERM).
"""
