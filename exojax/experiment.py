"""An experiment = one TOML file: env, agent, training and evaluation settings, versioned.

`load_experiment(path, overrides)` reads it strictly (unknown keys, wrong types and
out-of-range values fail naming the file and the key), `save_resolved` writes the fully
resolved config (every field, so a run folder documents itself and reloads to the same
`ExperimentConfig`), `make_env` builds the exo env of `cfg.env`.

File layout (see experiments/*.toml):

    config_version = 1
    name = "paper"
    seed = 0
    [env] ...  [env.model] ...  [env.user] ...  [env.obs] ...   (exojax.sim.env_config.EnvConfig)
    [agent] ...                                                 (exojax.agents.ddpg.Config)
    [train] ...                                                 (TrainConfig below)
    [eval] ...                                                  (EvalConfig below)
    [finetune] ...                                              (exojax.agents.apg.Config)

Importing this module does not import jax (the agent and env are imported on use).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Sequence

from exojax import __version__
from exojax.config import ConfigError, apply_overrides, dump_toml, from_dict, load_toml, to_dict
from exojax.eval.protocol import REPETITIONS, SCALES, STAGES
from exojax.gait import JOINTS

if TYPE_CHECKING:  # pragma: no cover
    from exojax.sim.env import ExoGaitEnv
    from exojax.sim.env_config import EnvConfig

CONFIG_VERSION = 1
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """How long to train and how the host loop chunks, logs and checkpoints it.

    One chunk = `chunk_iterations` fused iterations (each steps all `agent.num_envs` envs
    once) compiled as one program; the host sees the state only between chunks, so a chunk
    is the unit of metrics rows, progress lines and checkpoints. Changing the chunking
    changes nothing in the learning, but resume is exact only with the same chunking.
    """

    # Env steps over all envs, rounded up to whole chunks (one compiled program per run).
    num_env_steps: int = 2_000_000
    chunk_iterations: int = 250
    checkpoint_every: int = 10  # chunks; a checkpoint is also written at the end
    keep_checkpoints: int = 3
    # The replay buffer dominates checkpoint size (1 M transitions x 2 x obs ~ 190 MB at the
    # paper layout) but without it a resumed run is not the run that was interrupted.
    save_buffer: bool = True
    # Progress display: a tqdm bar on a terminal, periodic lines otherwise ("auto").
    progress: Literal["auto", "bar", "lines", "none"] = "auto"
    # Which actor the exported policy is: the online actor, or the target actor (the
    # Polyak average of the online one over the last ~1 / tau actor updates, so it is less
    # tied to the last updates' noise). The comparison: docs/results/README.md (Ablations,
    # `online_actor`); experiments/checkpoint_eval.py measures both actors per checkpoint.
    export_actor: Literal["online", "target"] = "online"
    # Also write every metrics.csv row as TensorBoard scalars in RUN/tensorboard/ (needs the
    # optional tensorboardX: pip install 'exojax[tensorboard]'); metrics.csv stays the record.
    tensorboard: bool = False
    # Validation during training (0 = off). Every `eval_every` env steps (at the end of the first
    # chunk that reaches each multiple, and at the end of training) the actor `export_actor`
    # names runs a small fixed protocol: the validation set (eval.validation_set) with Stage 2's
    # protocol and eval.seed, `eval_scales` x `eval_repetitions` episodes per pattern. Its MAE per
    # joint goes to metrics.csv (val_mae_<joint>_deg) and val_curve.png; the training itself
    # (its random streams, parameters and metrics) is the same as without it.
    eval_every: int = 0
    eval_scales: tuple[float, ...] = (0.6, 0.9, 1.2)
    eval_repetitions: int = 1
    # The exported policy: the actor at the end of training ("last"), or the one of the
    # evaluation with the lowest mean validation MAE over the tracked joints ("best", kept in
    # memory and in checkpoints, so no re-run is needed; needs eval_every > 0).
    export: Literal["last", "best"] = "last"

    def __post_init__(self) -> None:
        if self.export_actor not in ("online", "target"):
            raise ValueError(f"train.export_actor = {self.export_actor!r}: must be online or target")
        if self.export not in ("last", "best"):
            raise ValueError(f"train.export = {self.export!r}: must be last or best")
        if not self.eval_every >= 0:
            raise ValueError(f"train.eval_every = {self.eval_every}: must be >= 0 (0 = no validation during training)")
        if self.export == "best" and self.eval_every == 0:
            raise ValueError("train.export = \"best\" needs train.eval_every > 0 (the best is chosen on the "
                             "validation runs during training)")
        if not self.eval_scales or any(not 0.0 < s <= 2.0 for s in self.eval_scales):
            raise ValueError(f"train.eval_scales = {list(self.eval_scales)}: need at least one scale, each in (0, 2]")
        if not self.eval_repetitions >= 1:
            raise ValueError(f"train.eval_repetitions = {self.eval_repetitions}: must be >= 1")
        for name in ("num_env_steps", "chunk_iterations", "checkpoint_every", "keep_checkpoints"):
            v = getattr(self, name)
            if not v >= 1:
                raise ValueError(f"train.{name} = {v}: must be >= 1")
        if self.progress not in ("auto", "bar", "lines", "none"):
            raise ValueError(f"train.progress = {self.progress!r}: must be auto, bar, lines or none")


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """The evaluation protocol of `exojax evaluate` (paper: 8 scales x 10 repetitions per pattern)."""

    seed: int = 0  # seeds the protocol's random baseline / user draws (same on every run)
    repetitions: int = REPETITIONS
    scales: tuple[float, ...] = SCALES
    # Stages of `exojax train --evaluate`: 1, 2 and "val" (the validation set, Stage 2's protocol).
    stages: tuple[int | str, ...] = (1, 2)
    unseen_set: str = "unseen"  # Stage 2 patterns: a set name under datasets/ or a folder
    # Patterns of the validation stage (choices are made on it and on Stage 1, never on Stage 2).
    validation_set: str = "validation"

    def __post_init__(self) -> None:
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"eval.seed = {self.seed}: must be in [0, 2^32)")
        if not self.repetitions >= 1:
            raise ValueError(f"eval.repetitions = {self.repetitions}: must be >= 1")
        if not self.scales or any(not 0.0 < s <= 2.0 for s in self.scales):
            raise ValueError(f"eval.scales = {list(self.scales)}: need at least one scale, each in (0, 2]")
        if (not self.stages or any(isinstance(s, bool) or s not in STAGES for s in self.stages)
                or len(set(self.stages)) != len(self.stages)):
            raise ValueError(f"eval.stages = {list(self.stages)}: must be distinct entries of 1, 2, \"val\"")
        if not self.unseen_set:
            raise ValueError("eval.unseen_set must not be empty")
        if not self.validation_set:
            raise ValueError("eval.validation_set must not be empty")


def _env_config_type() -> type:
    from exojax.sim.env_config import EnvConfig

    return EnvConfig


def _agent_config_type() -> type:
    from exojax.agents.ddpg.config import Config

    return Config


def _finetune_config_type() -> type:
    from exojax.agents.apg.config import Config

    return Config


def _default_finetune() -> Any:
    return _finetune_config_type()()


def _default_env() -> Any:
    return _env_config_type()()


def _default_agent() -> Any:
    return _agent_config_type()()


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """Everything that defines a training run (and its evaluation), resolved and validated."""

    config_version: int = CONFIG_VERSION
    name: str = "experiment"  # run folders are named <name>-seed<seed>-<timestamp>
    seed: int = 0  # the agent's root seed (init, env draws, exploration, replay sampling)
    # The exojax version that resolved this config (set by `exojax train`; "" = not run yet).
    exojax_version: str = ""
    env: "EnvConfig" = dataclasses.field(default_factory=_default_env)
    agent: Any = dataclasses.field(default_factory=_default_agent)  # exojax.agents.ddpg.Config
    train: TrainConfig = TrainConfig()
    eval: EvalConfig = EvalConfig()
    # `exojax finetune`: gradient fine-tuning of the trained policy (exojax.agents.apg.Config).
    finetune: Any = dataclasses.field(default_factory=_default_finetune)

    def __post_init__(self) -> None:
        if self.config_version != CONFIG_VERSION:
            raise ValueError(f"config_version = {self.config_version}: this exojax reads version {CONFIG_VERSION}")
        if not _NAME.match(self.name):
            raise ValueError(f"name = {self.name!r}: use letters, digits and _ . + - (it names the run folder)")
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"seed = {self.seed}: must be in [0, 2^32)")
        agent = self.agent
        if getattr(agent, "scheduled", False) and agent.schedule_env_steps == 0:
            # The agent's lr / noise schedules end with the run: its length is train.num_env_steps
            # (written into the resolved config, so a resumed or reloaded run keeps the same schedule).
            object.__setattr__(self, "agent", agent.replace(schedule_env_steps=self.train.num_env_steps))

    def replace(self, **changes: Any) -> "ExperimentConfig":
        """A copy with some top-level fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def _field_types() -> dict[str, type]:
    # Resolved lazily: EnvConfig / ddpg.Config live in modules that import numpy / mujoco.
    return {"env": _env_config_type(), "agent": _agent_config_type(), "train": TrainConfig, "eval": EvalConfig,
            "finetune": _finetune_config_type()}


def experiment_from_dict(data: dict[str, Any], *, source: str = "config") -> ExperimentConfig:
    """Validate a nested dict (a parsed TOML file) into an ExperimentConfig."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: an experiment must be a table")
    if "config_version" not in data:
        raise ConfigError(f"{source}: config_version is missing; add `config_version = {CONFIG_VERSION}` "
                          "at the top of the file")
    version = data["config_version"]
    if isinstance(version, bool) or not isinstance(version, int):
        raise ConfigError(f"{source}: config_version must be an integer, got {version!r}")
    if version != CONFIG_VERSION:
        raise ConfigError(f"{source}: config_version = {version}, but this exojax ({__version__}) reads "
                          f"config_version {CONFIG_VERSION}; convert the file or use the exojax that wrote it")
    top = {f.name for f in dataclasses.fields(ExperimentConfig)}
    unknown = sorted(set(data) - top)
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(top))}")
    types = _field_types()
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in types:
            kwargs[key] = from_dict(types[key], value, source=source, prefix=key)
        else:
            kwargs[key] = _scalar(key, value, source)
    try:
        return ExperimentConfig(**kwargs)
    except ValueError as err:
        raise ConfigError(f"{source}: {err}") from None


def _scalar(key: str, value: Any, source: str) -> Any:
    want = {"config_version": int, "seed": int, "name": str, "exojax_version": str}[key]
    if want is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ConfigError(f"{source}: {key} must be an integer, got {value!r}")
    if want is str and not isinstance(value, str):
        raise ConfigError(f"{source}: {key} must be a string, got {value!r}")
    return value


def load_experiment(path: str | Path, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Read an experiment TOML file, apply `key=value` overrides (`agent.actor_lr=3e-4`), validate.

    Errors (ConfigError, a ValueError) name the file, the key and the value; a key that
    came from an override is reported with `--set`.
    """
    path = Path(path)
    data = load_toml(path)
    source = str(path)
    if overrides:
        data = apply_overrides(data, list(overrides))
        source = f"{path} with --set {' '.join(overrides)}"
    return experiment_from_dict(data, source=source)


def to_toml(cfg: ExperimentConfig) -> str:
    """The resolved config as TOML text (every field), with a short header."""
    head = (f"# Resolved exojax experiment (config_version {cfg.config_version}); every field is listed.\n"
            f"# Reload with exojax.experiment.load_experiment; angles in degrees, torques in N m.\n")
    return head + dump_toml(to_dict(cfg))


def save_resolved(cfg: ExperimentConfig, path: str | Path) -> Path:
    """Write `cfg` as TOML to `path` (atomically: a reader never sees half a file)."""
    path = Path(path)
    text = to_toml(cfg)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def make_env(env_cfg: "EnvConfig") -> "ExoGaitEnv":
    """The training env of an EnvConfig (builds the model, loads the pattern sets; the PD prior when residual)."""
    from exojax.sim.env import ExoGaitEnv
    from exojax.sim.wrappers import ResidualPDWrapper, residual_prior

    env = ExoGaitEnv(env_cfg)
    if env_cfg.residual.enabled:  # the agent learns a correction to the PD prior
        env = ResidualPDWrapper(env, residual_prior(env, env_cfg.residual))
    return env


def action_names(env_cfg: "EnvConfig") -> list[str]:
    """Names of the policy's actions, in action order: exo_<joint>_<side> (affected side first); on the
    impedance drive with a suffix per driver input: all `.offset` then all `.torque` entries."""
    names = [f"exo_{j}_{s}" for s in env_cfg.actuated_sides for j in JOINTS]
    if env_cfg.drive == "torque":
        return names
    kinds = env_cfg.driver.action.split("+")
    return [f"{n}.{k}" for k in kinds for n in names]


def action_scales(env_cfg: "EnvConfig") -> tuple[list[float], str]:
    """Physical value of action +1 per action and the unit: N m (torque drive), or the driver's
    setpoint offset (rad) and / or feedforward torque (N m) on the impedance drive."""
    n = 3 * len(env_cfg.actuated_sides)
    if env_cfg.drive == "torque":
        return [float(env_cfg.torque_limit)] * n, "N m"
    d = env_cfg.driver
    unit = {"offset": "rad", "torque": "N m", "offset+torque": "rad (offsets), N m (torques)"}[d.action]
    return list(d.scale_per_action(len(env_cfg.actuated_sides))), unit


def action_expos(env_cfg: "EnvConfig") -> list[float]:
    """The driver's action-curve exponent e per action, in the order of `action_scales` (0 = linear;
    all 0 on the torque drive)."""
    if env_cfg.drive == "torque":
        return [0.0] * (3 * len(env_cfg.actuated_sides))
    return list(env_cfg.driver.expo_per_action(len(env_cfg.actuated_sides)))


def tracked_joints(env_cfg: "EnvConfig") -> list[str]:
    """Names of the tracked joints in the env's metrics: hip, knee, ankle (+ `<joint>_other`)."""
    names = list(JOINTS)
    if env_cfg.actuated == "both":
        names += [f"{j}_other" for j in JOINTS]
    return names
