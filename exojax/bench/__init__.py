"""Benchmarks: scripts that print figures (never tests).

`exojax bench SECTION` runs one section module of this package: each section module
exposes `run(quick: bool = False, timeout: float = ..., log=print) -> str`, which measures,
logs rows as it goes and returns its Markdown report. `exojax.bench.physics` is the MJX vs
native MuJoCo physics benchmark, `env` the full env against bare physics, `agent` the learner.
"""
