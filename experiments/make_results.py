"""Assemble the README's results section from committed evaluation outputs.

Reads `docs/results/<entry>/stage{1,2}_overall.csv` (and by-speed tables) written by
`exojax evaluate` for the learned controllers and the baselines, plus each run's
`run_info.json` (wall time, hardware), and writes `docs/results/summary.md`; with
`--readme` it also replaces the block between the results markers in README.md, so every
number in the README comes from a file an evaluation wrote.

    python experiments/make_results.py --readme
    python experiments/make_results.py --check   # exit 1 with a diff if either file is stale
"""

from __future__ import annotations

import argparse
import csv
import difflib
import json
from pathlib import Path

from exojax.gait import JOINTS

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"

# (label, folder under docs/results) in table order
ENTRIES = (
    ("DDPG, `default.toml` (the physics-rate driver, ankle offsets +-10 deg), seed 0", "default"),
    ("DDPG, torque drive (`torque.toml`), seed 0", "torque"),
    ("DDPG, torque drive, seeds 0-2 as one ensemble (`exojax ensemble`, mean action)", "torque_ensemble3"),
    ("DDPG, torque drive, seeds 3-5 as one ensemble (replicate: `exojax sweep --seeds 3-5 --ensemble`)",
     "torque_seeds345_ensemble"),
    ("DDPG, torque drive, 3 + 3 with-phase seeds as one ensemble", "mixed_ensemble6"),
    ("DDPG, torque drive with the gait phase (`env.obs.phase = true`), seed 0",
     "with_phase"),
    ("DDPG, torque drive with the gait phase, 3 seeds as one ensemble", "with_phase_ensemble3"),
    ("DDPG, `paper.toml`", "paper"),
    ("computed torque (perfect model + PD), torque drive", "baselines/computed-torque"),
    ("PD (gains searched on training patterns), torque drive", "baselines/pd"),
    ("zero (the user alone)", "baselines/zero"),
)
# Single changes to the torque-drive recipe with the gait phase, one seed each.
ABLATIONS = (
    ("with-phase torque recipe, online actor exported (the run before `export_actor`)", "ablations/online_actor"),
    ("+ augment: blend, p 0.5 (online actor)", "ablations/augment_blend"),
    ("+ augment: blend + offset +-10 deg, p 0.6 (online actor)", "ablations/augment_offset"),
    ("with-phase torque recipe (target actor exported)", "with_phase"),
    ("+ 128 individual training curves (`desired_trials`), half the episodes", "ablations/desired_trials"),
    ("continued to 2 M env steps (resumed from the 1 M run)", "ablations/steps_2m"),
    ("+ residual on the PD prior (`[env.residual]`, scale 0.5)", "ablations/residual_pd"),
    ("200 Hz control (`control_dt` 0.005, gamma 0.995, preview 2/4/8 steps: same horizons in s)",
     "ablations/control_200hz"),
    ("ankle reward weight 2 (`env.joint_weights` 1 / 1 / 2)", "ablations/ankle_weight2"),
    ("exploration noise sigma 0.1 (`agent.noise_sigma`, paper 0.3)", "ablations/noise_sigma01"),
    ("+ residual on a soft PD prior at the ankle alone (kp 600, kd 5, ankle scale 0.5; hip / knee plain)",
     "ablations/ankle_prior"),
    ("+ foot-sole force in the observation (`env.obs.foot_force`: vertical GRF per foot / body weight)",
     "ablations/foot_force"),
    ("+ per-episode error of the observed phase, uniform +-0.08 cycles (`env.obs.phase_noise`)",
     "ablations/phase_noise08"),
    ("no gait phase in the observation (`env.obs.phase = false`; the goal preview stays): `torque.toml`",
     "torque"),
)
# The paper's numbers (its text; the tables did not survive): Stage 1 / Stage 2 overall.
PAPER = {1: {"hip": None, "knee": 0.47, "ankle": 0.23}, 2: {"hip": None, "knee": 0.53, "ankle": 0.37}}


def _read(path: Path) -> list[dict]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def overall_row(folder: Path, stage: int) -> dict[str, str] | None:
    """'mean ± sd' per joint and the episode count, or None when that stage was not run."""
    path = folder / f"stage{stage}_overall.csv"
    if not path.exists():
        return None
    rows = {r["joint"]: r for r in _read(path)}
    out = {j: f"{float(rows[j]['mae_deg_mean']):.2f} ± {float(rows[j]['mae_deg_sd']):.2f}" for j in JOINTS}
    out["episodes"] = rows["hip"]["episodes"]
    return out


def stage_table(stage: int) -> list[str]:
    """One Markdown table: every entry's overall MAE per joint for `stage`, and the paper's."""
    lines = [f"| Stage {stage} controller | hip MAE deg | knee MAE deg | ankle MAE deg | episodes |",
             "|---|---|---|---|---|"]
    for label, sub in ENTRIES:
        row = overall_row(RESULTS / sub, stage)
        if row is not None:
            lines.append(f"| {label} | {row['hip']} | {row['knee']} | {row['ankle']} | {row['episodes']} |")
    p = PAPER[stage]

    def fmt(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.2f}"

    lines.append(f"| Rose et al. 2021, their OpenSim simulator (text) | {fmt(p['hip'])} | {fmt(p['knee'])} | "
                 f"{fmt(p['ankle'])} | 400 |")
    return lines


def ablation_table() -> list[str]:
    """Stage 1 and Stage 2 overall MAE of each ablation next to the default it changes."""
    lines = ["| change (seed 0) | Stage 1 hip / knee / ankle | Stage 2 hip / knee / ankle |",
             "|---|---|---|"]
    for label, sub in ABLATIONS:
        cells = []
        for stage in (1, 2):
            path = RESULTS / sub / f"stage{stage}_overall.csv"
            if not path.exists():
                break
            rows = {r["joint"]: float(r["mae_deg_mean"]) for r in _read(path)}
            cells.append(" / ".join(f"{rows[j]:.2f}" for j in JOINTS))
        if len(cells) == 2:
            lines.append(f"| {label} | {cells[0]} | {cells[1]} |")
    return lines if len(lines) > 3 else []


# Seed tables: (intro, seed-0 run, sweep of the other seeds), folders under docs/results.
SEED_TABLES = (
    ("The torque-drive recipe (`torque.toml`) over seeds (mean MAE per seed, deg; seeds 1-2 and 3-5 each trained "
     "as one vmapped `exojax sweep`, `docs/results/torque_seeds/`, `docs/results/torque_seeds345/`):", "torque",
     ("torque_seeds", "torque_seeds345")),
    ("With the gait phase (`env.obs.phase = true`) over seeds "
     "(`docs/results/with_phase_seeds/`):", "with_phase", ("with_phase_seeds",)),
)


def seed_table(base: str = "torque", sweeps: tuple[str, ...] = ("torque_seeds",)) -> list[str]:
    """A seed-0 run and the published seed sweeps' members: per seed, then mean ± SD across seeds."""
    import statistics
    import tomllib

    if not (RESULTS / base / "stage1_overall.csv").is_file():
        return []
    folders = [(0, RESULTS / base)]
    for sweep in sweeps:
        for m in sorted((RESULTS / sweep / "members").glob("*")):
            seed = tomllib.loads((m / "config.toml").read_text())["seed"]
            folders.append((int(seed), m))
    if len(folders) < 2:
        return []
    lines = ["| seed | Stage 1 hip / knee / ankle | Stage 2 hip / knee / ankle |", "|---|---|---|"]
    per_stage: dict[int, list[dict[str, float]]] = {1: [], 2: []}
    for seed, folder in folders:
        cells = []
        for stage in (1, 2):
            rows = {r["joint"]: float(r["mae_deg_mean"]) for r in _read(folder / f"stage{stage}_overall.csv")}
            per_stage[stage].append(rows)
            cells.append(" / ".join(f"{rows[j]:.2f}" for j in JOINTS))
        lines.append(f"| {seed} | {cells[0]} | {cells[1]} |")
    agg = []
    for stage in (1, 2):
        vals = per_stage[stage]
        agg.append(" / ".join(f"{statistics.mean(v[j] for v in vals):.2f} ± {statistics.stdev(v[j] for v in vals):.2f}"
                              for j in JOINTS))
    lines.append(f"| mean ± SD over {len(folders)} seeds | {agg[0]} | {agg[1]} |")
    return lines


# The drive comparison: (drive, controller, folder or seed folders). Seed entries are the seed-0
# run plus sweep members, shown as mean ± SD over seeds of the per-seed mean MAE.
DRIVE_ROWS = (
    ("-", "zero (the user alone)", ("baselines/zero",)),
    ("torque", "PD, 100 Hz held torque", ("baselines/pd",)),
    ("torque", "computed torque, 100 Hz held torque", ("baselines/computed-torque",)),
    ("torque", "DDPG (`torque.toml`, 1 M env steps), seeds 0-2", ("torque", "torque_seeds/members/*")),
    ("impedance", "PD driver, zero action (`pd`)", ("driver/pd",)),
    ("impedance", "computed torque at physics rate", ("driver/computed-torque",)),
    ("impedance", "oracle: computed torque that knows the user's torque", ("driver/oracle",)),
    ("impedance", "DDPG, setpoint offsets +-0.5 deg (300 k env steps), seeds 0-2", ("driver/ddpg/members/*",)),
    ("impedance", "DDPG, setpoint offsets +-0.5 deg through the expo curve e = 0.8 (300 k env steps), seeds 0-2",
     ("driver/ddpg_expo08/members/*",)),
    ("impedance", "DDPG, `default.toml`: goal preview to 16 steps, ankle offsets +-10 deg (expo 0.99), "
     "300 k env steps, seeds 0-2", ("learner/preview16_ankle10/members/*",)),
    ("impedance", "DDPG, the same with the hip's and knee's offsets +-5 deg as well (expo 0.98), seeds 0-2",
     ("learner/preview16_allwide/members/*",)),
)
# What the policy commands on the driver (`env.driver.offset_range_deg`, `action_expo`; summary only).
DRIVER_ACTION_ROWS = (
    ("impedance", "PD driver, zero action (`pd`)", ("driver/pd",)),
    ("impedance", "DDPG, offsets +-0.5 deg, linear", ("driver/ddpg/members/*",)),
    ("impedance", "DDPG, offsets +-0.5 / 0.5 / 0.1 deg (hip / knee / ankle), linear",
     ("driver/ddpg_ankle01/members/*",)),
    ("impedance", "DDPG, offsets +-0.5 deg, expo 0.8", ("driver/ddpg_expo08/members/*",)),
    ("impedance", "DDPG, offsets +-0.5 deg, expo 0.8, reward joint weights 1 / 1 / 2 (`env.joint_weights`)",
     ("driver/ddpg_expo08_w112/members/*",)),
    ("impedance, both legs", "PD driver on both legs (`env.actuated = \"both\"`), zero action",
     ("driver/pd_both_legs/pd",)),
    ("impedance, both legs", "DDPG, offsets +-0.5 deg, expo 0.8, both legs (6 actions, reward on both legs)",
     ("driver/ddpg_expo08_both_legs/members/*",)),
)
# Learner options on the driver (`[agent]`; summary only): the expo-0.8 setting as the base, one
# option changed per row, each 3 seeds trained as one sweep for 300 k env steps.
LEARNER_ROWS = (
    ("impedance", "DDPG, expo 0.8 (the base: 1-step returns, no smoothness)", ("driver/ddpg_expo08/members/*",)),
    ("impedance", "+ 3-step returns (`agent.n_step = 3`)", ("learner/expo08_nstep3/members/*",)),
    ("impedance", "+ action smoothness (`agent.smooth_temporal = 0.3`, `smooth_spatial = 0.3`)",
     ("learner/expo08_caps03/members/*",)),
    ("impedance", "+ cosine schedules of learning rate and noise to 0.1 x (`agent.lr_schedule`, `noise_schedule`)",
     ("learner/expo08_sched/members/*",)),
    ("impedance", "+ action smoothness on the ankle only (`smooth_weights = [0, 0, 1]`, temporal 0.5, spatial 0.5)",
     ("learner/expo08_ankle_caps/members/[012]",)),
    ("impedance", "+ action smoothness on the ankle only (`smooth_weights = [0, 0, 1]`, temporal 2, spatial 0.5)",
     ("learner/expo08_ankle_caps/members/[345]",)),
    ("impedance", "+ C51 distributional critic (`agent.critic_type = \"c51\"`, 101 atoms on [-40, 0])",
     ("learner/expo08_c51/members/*",)),
    ("impedance", "+ goal preview 1, 2, 4, 8 and 16 control steps ahead (`env.obs.preview_steps`; the base: 1, 2, 4)",
     ("learner/expo08_preview16/members/*",)),
    ("impedance", "+ goal preview to 16 steps, the ankle left to the driver "
     "(`env.driver.offset_range_deg = [0.5, 0.5, 0]`)",
     ("learner/expo08_preview16_ankle0/members/*",)),
    ("impedance", "+ goal preview to 16 steps and action smoothness on the ankle only (temporal 2, spatial 0.5)",
     ("learner/expo08_preview16_ankle_caps/members/*",)),
    ("impedance", "+ goal preview to 16 steps, the reward's ankle weight 10 x the hip's and knee's "
     "(`env.joint_weights = [0.1, 0.1, 1]`)",
     ("learner/expo08_preview16_w_ankle10/members/*",)),
    ("impedance", "+ goal preview to 16 steps, the ankle's offsets +-10 deg through expo 0.99 "
     "(`env.driver.offset_range_deg = [0.5, 0.5, 10]`, `action_expo = [0.8, 0.8, 0.99]`): `default.toml`",
     ("learner/preview16_ankle10/members/*",)),
    ("impedance", "+ goal preview to 16 steps, every joint's offsets widened: +-5 / 5 / 10 deg through expo "
     "0.98 / 0.98 / 0.99", ("learner/preview16_allwide/members/*",)),
    ("impedance", "+ goal preview to 16 steps, the knee's and ankle's offsets widened: +-0.5 / 5 / 10 deg through "
     "expo 0.8 / 0.98 / 0.99", ("learner/preview16_knee5/members/*",)),
    ("impedance", "`default.toml` with the reward's ankle weight 2 x the hip's and knee's (`env.joint_weights = "
     "[1, 1, 2]`)", ("learner/ankle10_w112/members/*",)),
    ("impedance", "`default.toml` with 600 k env steps (`train.num_env_steps`)", ("learner/ankle10_600k/members/*",)),
    ("impedance", "`default.toml` with the goal preview to 32 steps (`env.obs.preview_steps = [1, 2, 4, 8, 16, 32]`)",
     ("learner/ankle10_preview32/members/*",)),
    ("impedance", "`default.toml` with cosine schedules of learning rate and noise to 0.1 x (`agent.lr_schedule`, "
     "`noise_schedule`)", ("learner/ankle10_sched/members/*",)),
)
# The driver's best option on the torque drive, in a run short enough for 15 minutes whole (summary only).
TORQUE_ROWS = (
    ("torque", "DDPG, `torque.toml` (goal preview 1, 2, 4; 1 M env steps)", ("torque", "torque_seeds/members/*")),
    ("torque", "DDPG, `torque.toml`, 400 k env steps", ("learner/torque_default_400k/members/*",)),
    ("torque", "DDPG, goal preview 1, 2, 4, 8, 16 (`env.obs.preview_steps`), 400 k env steps",
     ("learner/torque_preview16_400k/members/*",)),
)
# Sampling MPC on the simulator (`--controller mpc`, docs/results/driver/mpc_floor/): one repetition per
# pattern x scale, so every row here runs the same 40 / 64 / 112 episodes (summary only).
MPC_ROWS = (
    ("impedance", "PD driver, zero action (`pd`)", ("driver/mpc_floor/pd",)),
    ("impedance", "sampling MPC around the driver: knows the model and the user, 32 plans over 16 control steps",
     ("driver/mpc_floor/mpc",)),
    ("impedance", "DDPG, expo 0.8, goal preview to 16 steps, member 0", ("driver/mpc_floor/ddpg/policy",)),
    ("impedance", "sampling MPC around the driver, the ankle's offsets +-10 deg "
     "(`default.toml`'s range; expo 0.8 at every joint)",
     ("driver/mpc_floor/mpc_ankle10/mpc",)),
    ("impedance", "the same planner scoring its plans with the ankle's reward weight 10 x the hip's and knee's "
     "(`env.joint_weights = [0.1, 0.1, 1]`)", ("driver/mpc_floor/mpc_ankle10_w/mpc",)),
)
# Gradient fine-tuning (`exojax finetune`, docs/results/finetune/) of the preview-16 members (summary only).
FINETUNE_ROWS = (
    ("impedance", "DDPG, expo 0.8, goal preview to 16 steps (the source policies)",
     ("learner/expo08_preview16/members/*",)),
    ("impedance", "the same policies fine-tuned by gradients through MJX (`exojax finetune`)",
     ("finetune/members/*",)),
    ("impedance", "the same, 128 envs per update, learning rate 1e-4, 400 updates",
     ("finetune/envs128_lr1e-4/members/*",)),
)
# The driver with its damping in the actuator (`env.driver.damping = "implicit"`): MJX keeps that
# damping implicit even while the motor saturates, native MuJoCo does not (summary only).
IMPLICIT_ROWS = (
    ("impedance, implicit damping", "PD driver, zero action (`pd`)", ("driver/implicit/pd",)),
    ("impedance, implicit damping", "DDPG, setpoint offsets +-2 deg (300 k env steps), seeds 0-2",
     ("driver/implicit/ddpg_offset2/members/*",)),
)


def _seed_folders(patterns: tuple[str, ...]) -> list[Path]:
    out = []
    for p in patterns:
        out += sorted(RESULTS.glob(p)) if any(c in p for c in "*?[") else [RESULTS / p]
    return [f for f in out if (f / "stage1_overall.csv").is_file()]


def drive_table(rows: tuple = DRIVE_ROWS, paper: bool = True) -> list[str]:
    """Stage 1, validation and Stage 2 mean MAE per joint of every controller on both drives (seeds: mean ± SD)."""
    import statistics

    lines = ["| drive | controller | seeds | Stage 1 hip / knee / ankle | validation hip / knee / ankle "
             "| Stage 2 hip / knee / ankle |", "|---|---|---|---|---|---|"]
    for drive, label, patterns in rows:
        folders = _seed_folders(patterns)
        if not folders:
            continue
        cells = []
        for prefix in ("stage1", "val", "stage2"):
            vals = [{r["joint"]: float(r["mae_deg_mean"]) for r in _read(f / f"{prefix}_overall.csv")}
                    for f in folders if (f / f"{prefix}_overall.csv").is_file()]
            if len(vals) != len(folders):
                cells.append("n/a")
            elif len(vals) == 1:
                cells.append(" / ".join(f"{vals[0][j]:.2f}" for j in JOINTS))
            else:
                cells.append(" / ".join(f"{statistics.mean(v[j] for v in vals):.2f} ± "
                                        f"{statistics.stdev(v[j] for v in vals):.2f}" for j in JOINTS))
        n = str(len(folders)) if len(folders) > 1 else "-"
        lines.append(f"| {drive} | {label} | {n} | {cells[0]} | {cells[1]} | {cells[2]} |")
    if len(lines) == 2:
        return []
    if not paper:
        return lines
    p1, p2 = (" / ".join("n/a" if PAPER[s][j] is None else f"{PAPER[s][j]:.2f}" for j in JOINTS) for s in (1, 2))
    lines.append(f"| torque | Rose et al. 2021, their OpenSim simulator (text) | - | {p1} | n/a | {p2} |")
    return lines


def sweep_time_lines(rows: tuple, shared: bool = True) -> list[str]:
    """Training wall time of each row's sweep (run.json), for the cost side of a comparison; `shared`: say that
    the sweeps shared the cores."""
    lines = []
    for _, label, patterns in rows:
        folders = _seed_folders(patterns)
        info = _read_json(folders[0].parent.parent / "run.json") if folders else {}
        attempts = info.get("attempts", info.get("sessions", []))
        train_s = info.get("train_s", sum(a.get("train_s", 0.0) for a in attempts))
        if train_s:
            n = len(info.get("members", folders))  # a grid sweep trains all its points in one program
            lines.append(f"- {label}: {n} members trained in {train_s / 60:.0f} min (wall, compile apart)")
    if lines and shared:
        lines.append("- These sweeps shared the 2 cores with other work (each other, tests), so their wall times "
                     "are not a speed comparison; `docs/benchmarks.md` has the clean throughput figures.")
    return lines


def _read_json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {}


def readme_block() -> str:
    """The README's results: the drive table alone, with a pointer to the full summary."""
    intro = ("Mean absolute tracking error of the affected leg (degrees; mean over episodes, for DDPG mean ± SD "
             "over seeds of each seed's mean), deterministic controllers, the paper's Stage 1 / Stage 2 protocol on "
             "our simulator, and the validation set (Stage 2's protocol on sources in neither stage) on which "
             "every option is chosen; Stage 2 is the test set. Made by `python experiments/make_results.py --readme` "
             "from `docs/results/`; every "
             "table (ensembles, seeds, ablations, per speed class, training cost) is in "
             "[docs/results/summary.md](docs/results/summary.md).")
    return "\n".join([intro, ""] + drive_table()) + "\n"


def speed_table(sub: str, stage: int) -> list[str]:
    """Per speed class MAE (mean ± sd) of one entry."""
    path = RESULTS / sub / f"stage{stage}_by_speed.csv"
    if not path.exists():
        return []
    groups: dict[str, dict[str, str]] = {}
    for r in _read(path):
        groups.setdefault(r["speed_class"], {})[r["joint"]] = (
            f"{float(r['mae_deg_mean']):.2f} ± {float(r['mae_deg_sd']):.2f}")
    lines = [f"| speed class (Stage {stage}, {sub}) | hip | knee | ankle |", "|---|---|---|---|"]
    lines += [f"| {c} | {g['hip']} | {g['knee']} | {g['ankle']} |" for c, g in groups.items()]
    return lines


def run_info_lines() -> list[str]:
    """Training wall time and hardware of the learned entries (from run_info.json)."""
    lines = []
    for label, sub in ENTRIES:
        info = RESULTS / sub / "run_info.json"
        if info.exists():
            d = json.loads(info.read_text())
            lines.append(f"- {label}: {d['env_steps']:,} env steps, {d['updates']:,} updates (UTD {d['utd']}), "
                         f"training {d['train_s'] / 60:.1f} min + compile {d['compile_s']:.0f} s on {d['hardware']}; "
                         f"{d['env_steps_per_s']:,.0f} env steps/s, {d['updates_per_s']:,.0f} updates/s.")
    return lines


def build() -> str:
    """The whole results block as Markdown."""
    out = ["Mean absolute tracking error of the affected leg (degrees; mean ± SD over episodes), "
           "deterministic controllers, the Stage 1 / Stage 2 protocol of the paper on our "
           "simulator. Made by `python experiments/make_results.py --readme` from "
           "`docs/results/*/stage*_overall.csv`.", ""]
    drives = drive_table()
    if drives:
        out += ["The exo's drive (`env.drive`; `docs/results/driver/`): the policy commanding torques held for "
                "10 ms, or setpoint offsets of a PD driver that runs every 1 ms physics step. Mean MAE, deg; "
                "DDPG as mean ± SD over seeds:", ""] + drives + [""]
    actions = drive_table(DRIVER_ACTION_ROWS, paper=False)
    if actions:
        out += ["What the policy commands on the driver (1 ms physics steps, 300 k env steps, seeds 0-2; "
                "`docs/results/driver/`): setpoint offsets per joint, through a linear map or the expo curve "
                "(1 - e) a + e a^3, whose slope near zero is 1 - e:", ""] + actions + [""]
    learner = drive_table(LEARNER_ROWS, paper=False)
    if learner:
        out += ["Learner options on the driver (expo 0.8 offsets, 1 ms physics steps, 300 k env steps, seeds 0-2 "
                "as one sweep each; `docs/results/learner/`):", ""] + learner + [""] + sweep_time_lines(LEARNER_ROWS)
        out += [""]
    torque = drive_table(TORQUE_ROWS, paper=False)
    if torque:
        out += ["The driver's best learner option on the torque drive, in a run short enough for 15 minutes "
                "with compile and evaluation (seeds 0-2 as one sweep; `docs/results/learner/`):", ""] + torque + [""]
        out += sweep_time_lines(TORQUE_ROWS[1:], shared=False) + [""]
    floor = drive_table(MPC_ROWS, paper=False)
    if floor:
        out += ["A controller that knows everything the simulator knows (`exojax evaluate --controller mpc`: at every "
                "control step, 32 action sequences tried on the MJX env itself over the next 16 control steps, the "
                "best one's first action applied; `docs/results/driver/mpc_floor/`), on one repetition of each "
                "protocol (40 Stage 1, 64 validation, 112 Stage 2 episodes; the same episodes in every row):", ""]
        out += floor + [""]
    tuned = drive_table(FINETUNE_ROWS, paper=False)
    if tuned and _seed_folders(FINETUNE_ROWS[1][2]):
        out += ["Gradient fine-tuning of the best driver policies (`exojax finetune`: backpropagation through "
                "short MJX rollouts, the policy's own env; `docs/results/finetune/`):", ""] + tuned + [""]
    implicit = drive_table(IMPLICIT_ROWS, paper=False)
    if implicit:
        out += ["The driver with its damping inside the exo actuator (`env.driver.damping = \"implicit\"`, "
                "kd up to 600 N m s/rad; `docs/results/driver/implicit/`). MJX keeps that damping implicit "
                "while the motor saturates and native MuJoCo does not, so these numbers are MJX's alone:", ""]
        out += implicit + [""]
    for stage in (1, 2):
        out += stage_table(stage) + [""]
    speed = speed_table("default", 1)
    if speed:
        out += speed + [""]
    for intro, base, sweep in SEED_TABLES:
        seeds = seed_table(base, sweep)
        if seeds:
            out += [intro, ""] + seeds + [""]
    ablations = ablation_table()
    if ablations:
        out += ["Ablations of the with-phase torque recipe (mean MAE, deg; `docs/results/ablations/`):", "",
                *ablations, ""]
    info = run_info_lines()
    if info:
        out += ["Training cost:", ""] + info + [""]
    return "\n".join(out).rstrip() + "\n"


def readme_with_block(readme_text: str, block: str, path: Path) -> str:
    """`readme_text` with the block between the results markers replaced by `block`."""
    if BEGIN not in readme_text or END not in readme_text:
        raise SystemExit(f"{path}: missing the markers {BEGIN} / {END}")
    head, rest = readme_text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + BEGIN + "\n" + block + END + tail


def stale_files() -> list[str]:
    """Unified diffs (committed -> regenerated) of summary.md and README.md where they are stale."""
    readme = ROOT / "README.md"
    summary = RESULTS / "summary.md"
    want = {summary: build(), readme: readme_with_block(readme.read_text(), readme_block(), readme)}
    diffs = []
    for path, text in want.items():
        have = path.read_text() if path.exists() else ""
        if have != text:
            rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
            diffs.append("".join(difflib.unified_diff(have.splitlines(True), text.splitlines(True),
                                                      f"{rel} (committed)", f"{rel} (make_results.py)")))
    return diffs


def main(argv: list[str] | None = None) -> int:
    """Write docs/results/summary.md (and the README block with --readme); --check only compares."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--readme", action="store_true", help="also replace the results block in README.md")
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 with a diff if summary.md or the README block is stale")
    a = p.parse_args(argv)
    if a.check:
        diffs = stale_files()
        for d in diffs:
            print(d)
        if diffs:
            print("stale: run `python experiments/make_results.py --readme`")
        return 1 if diffs else 0
    text = build()
    (RESULTS / "summary.md").write_text(text)
    print(text)
    if a.readme:
        readme = ROOT / "README.md"
        readme.write_text(readme_with_block(readme.read_text(), readme_block(), readme))
        print(f"updated {readme}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
