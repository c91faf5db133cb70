"""The paper's evaluation protocol as data: which episodes, in which order, with which user.

Stage 1 (seen patterns): the mean pattern of every desired speed class x desired scales
0.5, 0.6, ..., 1.2 x 10 repetitions (5 classes -> 400 episodes). Stage 2 (unseen patterns):
each unseen pattern, run at the stride time of the speed class it is assigned to (the
paper set each unseen pattern to one of the Stage 1 speeds; see `stage_patterns`), same
scales and repetitions. The validation stage `"val"` is Stage 2's protocol on the validation
set (sources in neither Stage 1 nor Stage 2): the stage on which options, hyperparameters
and checkpoints are chosen, so that Stage 2 stays a test set. In every episode the baseline
pattern, its scale (from the same 0.5..1.2 grid, so results can be grouped by it) and the
user's strength are drawn at random from a generator seeded by (seed, stage): the protocol
is the same on every run.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from exojax.config import ConfigError
from exojax.gait import SPEED_CLASSES, PatternSet

SCALES = tuple(round(0.5 + 0.1 * i, 1) for i in range(8))
REPETITIONS = 10
Stage = int | str  # 1, 2 or "val"
STAGES: tuple[Stage, ...] = (1, 2, "val")
# The stage's entry in the protocol's seed (build_protocol): fixed numbers, so adding a stage
# never changes another stage's episodes.
_STAGE_SEED = {1: 1, 2: 2, "val": 3}


def check_stage(stage: object) -> Stage:
    """`stage` if it is one of STAGES (1, 2, "val"; "1" / "2" as text too), else ValueError."""
    if isinstance(stage, str) and stage in ("1", "2"):
        stage = int(stage)
    if isinstance(stage, bool) or stage not in STAGES:
        raise ConfigError(f"stage {stage!r}: must be 1, 2 or 'val'")
    return stage  # type: ignore[return-value]


def stage_prefix(stage: Stage) -> str:
    """File-name prefix of a stage's results: stage1, stage2, val."""
    return "val" if check_stage(stage) == "val" else f"stage{stage}"


def parse_stages(text: str, *, option: str = "--stages") -> tuple[Stage, ...]:
    """'1,2' -> (1, 2); '1,val' -> (1, 'val'); 'all' -> (1, 2) (the paper's stages)."""
    if text.strip() == "all":
        return (1, 2)
    parts = [t.strip() for t in text.split(",") if t.strip()]
    try:
        stages = tuple(check_stage(t) for t in parts)
    except ValueError:
        stages = ()
    if not stages or len(set(stages)) != len(stages):
        raise ConfigError(f"{option} {text!r}: expected a comma-separated list of distinct stages 1, 2, val "
                         "(or all = 1,2)")
    return stages


@dataclass(frozen=True)
class Protocol:
    """A list of episodes (one row per episode) over a fixed pattern set."""

    stage: Stage
    patterns: PatternSet  # the desired patterns the episodes index into
    rows: list[dict]  # per episode: pattern, speed_class, scale, repetition, baseline, ...
    desired_index: np.ndarray
    desired_scale: np.ndarray
    baseline_index: np.ndarray
    baseline_scale: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    user_torque_limit: np.ndarray

    def __len__(self) -> int:
        return len(self.rows)


def stage_patterns(stage: Stage, desired: PatternSet, unseen: PatternSet | None = None) -> PatternSet:
    """The desired patterns a stage runs.

    Stage 1: the mean pattern of every desired speed class. Stage 2: the unseen patterns,
    each assigned to a Stage 1 speed class and run at that class's stride time. The
    assignment ranks the unseen patterns by their own stride time and splits them into as
    many equal, contiguous groups as there are classes (slowest group -> slowest class),
    so every speed class is covered, as in the paper's Stage 2. Stage "val": the same for
    the validation set, passed as `unseen`.
    """
    stage = check_stage(stage)
    by_class = {p.speed_class: p for p in desired if p.statistic == "mean"}
    order = [c for c in SPEED_CLASSES if c in by_class] + sorted(set(by_class) - set(SPEED_CLASSES))
    if not order:
        raise ConfigError(f"{desired.folder}: no pattern with statistic 'mean' to evaluate")
    if stage == 1:
        return PatternSet(tuple(by_class[c] for c in order), desired.folder, desired.set)
    if stage in (2, "val"):
        if unseen is None or len(unseen) == 0:
            what = "stage 2 needs a non-empty unseen" if stage == 2 else "stage val needs a non-empty validation"
            raise ConfigError(f"{what} pattern set")
        classes = sorted(order, key=lambda c: -by_class[c].stride_time_s)  # slowest first
        ranked = sorted(range(len(unseen)), key=lambda i: (-unseen[i].stride_time_s, unseen[i].name))
        groups = np.array_split(np.asarray(ranked), len(classes))
        assigned = {}
        for cls, members in zip(classes, groups):
            for i in members:
                ref = by_class[cls]
                assigned[int(i)] = dataclasses.replace(unseen[int(i)], speed_class=cls, stride_time_s=ref.stride_time_s)
        return PatternSet(tuple(assigned[i] for i in range(len(unseen))), unseen.folder, unseen.set)
    raise AssertionError(stage)  # check_stage admits nothing else


def build_protocol(
    stage: Stage,
    patterns: PatternSet,
    baseline: PatternSet,
    *,
    seed: int,
    kp_range: tuple[float, float],
    kd_range: tuple[float, float],
    torque_limit_range: tuple[float, float],
    scales: tuple[float, ...] = SCALES,
    repetitions: int = REPETITIONS,
) -> Protocol:
    """Every pattern x scale x repetition exactly once, with seeded random users."""
    rng = np.random.default_rng([seed, _STAGE_SEED[check_stage(stage)], 0xE7A1])
    rows, d_idx, d_scale = [], [], []
    for i, p in enumerate(patterns):
        for s in scales:
            for r in range(repetitions):
                rows.append({"pattern": p.name, "speed_class": p.speed_class, "scale": s, "repetition": r})
                d_idx.append(i)
                d_scale.append(s)
    n = len(rows)
    b_idx = rng.integers(0, len(baseline), n)
    b_scale = rng.choice(np.asarray(scales), n)
    kp = rng.uniform(*kp_range, n)
    kd = rng.uniform(*kd_range, n)
    lim = rng.uniform(*torque_limit_range, n)
    for row, b, bs in zip(rows, b_idx, b_scale):
        row["baseline"] = baseline[int(b)].name
        row["baseline_subject"] = baseline[int(b)].subject
        row["baseline_scale"] = float(bs)
    return Protocol(
        stage=stage,
        patterns=patterns,
        rows=rows,
        desired_index=np.asarray(d_idx, np.int32),
        desired_scale=np.asarray(d_scale, np.float32),
        baseline_index=b_idx.astype(np.int32),
        baseline_scale=b_scale.astype(np.float32),
        kp=kp.astype(np.float32),
        kd=kd.astype(np.float32),
        user_torque_limit=lim.astype(np.float32),
    )
