"""The user-facing pipeline: run folders and the `exojax train`, `export` and `sweep` commands.

- `runs`: run-folder creation, locking, validation and the metrics CSV.
- `trainer`: the training session (fused chunks, metrics rows, checkpoints, export).
- `train`, `export`, `sweep`: the CLI subcommand modules (jax imported inside `run`).
"""
