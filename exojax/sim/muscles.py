"""The 9 Gait10dof18musc muscles per leg as unexcited MuJoCo muscles on fixed tendons.

Only passive forces act (the paper's user model). Each muscle's path is a fixed tendon,
length l(q) = sum_j c_j q_j, with constant moment arms c_j = dl/dq_j (m/rad) over the
joints it spans; the constant part of the musculotendon length is folded into the
actuator's `lengthrange`. MuJoCo's muscle has a rigid tendon, so the normalised fibre
length is L = (l_MT - l_ts) / l_opt, exactly as a rigid-tendon Thelen muscle; we set
`lengthrange` so that L = 1 (passive onset) at the posture `slack_deg`.

Moment arms (magnitudes, metres, at neutral standing) are literature values for the
Delp 1990 / Gait2392 lower-limb paths that Gait10dof18musc lumps together (Delp et al.
1990 IEEE TBME 37:757, Arnold et al. 2010 Ann Biomed Eng 38:269, Fig. of moment arm vs
angle at 0 deg): hip extensors 0.06-0.07 (hamstrings), 0.06 (glut_max); hip flexors
0.045 (iliopsoas), 0.04 (rect_fem); knee flexors 0.03 (hamstrings), 0.028 (bifemsh),
0.02 (gastroc); knee extensors 0.045 (vasti, rect_fem via the patella); ankle
plantarflexors 0.05 (Achilles: gastroc, soleus); dorsiflexor 0.037 (tib_ant). They were
not fitted to OpenSim output (no OpenSim here): they are constants, while the real arms
vary by +-30 % over the range. Signs: c_j > 0 when the muscle lengthens as q_j grows
(hip extensors at hip flexion, knee extensors at knee flexion, plantarflexors at
dorsiflexion); the passive tendon force F <= 0 then gives torque c_j F, which always
opposes further stretch.

Passive onsets `slack_deg` (posture at which L = 1) were set so the model's passive
joint moments land near clinical passive-moment data (Silder et al. 2007 J Biomech
40:2628; Riener & Edrich 1999 J Biomech 32:539): hamstrings taut past 40 deg hip flexion
with the knee straight (straight-leg raise: ~75 Nm at 90 deg), glut_max past 45 deg
flexion, iliopsoas at hip extension beyond 0 (~10 Nm at -30 deg), rect_fem past 55 deg
and vasti past 70 deg knee flexion (~45 Nm at 105 deg), bifemsh at knee extension beyond
10 deg flexion, gastroc / soleus past 10 / 15 deg dorsiflexion (~25 Nm at 25 deg, knee
straight), tib_ant at plantarflexion beyond -15 deg. A rigid tendon and constant arms
make the curves stiffer toward the range ends than the real (compliant-tendon) muscles.

Passive curve: MuJoCo's passive force is quadratic in L from 1 to b = (1 + lmax) / 2 and
linear beyond, scaled by fpmax. `passive_params()` gives the (fpmax, lmax) that fit Thelen 2003's
exp(kPE (L - 1) / e0) curve (kPE 4, e0 0.6: F = F0 at L = 1.6) by least squares on the
relative error over L in [1, 1.6]: fpmax 1.2163, lmax 2.2239. Within ~25 % of Thelen for
L <= 1.4 (where gait stays); beyond 1.5 MuJoCo's curve is softer (0.58 F0 at 1.6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# MuJoCo's default operating range of normalised length (only the active force uses it).
OPERATING_RANGE = (0.75, 1.05)
# Thelen 2003 passive parameters shared by every Gait2392 / Gait10dof18musc muscle.
THELEN_KPE = 4.0
THELEN_E0 = 0.6


@dataclass(frozen=True)
class Muscle:
    """One muscle: Gait10dof18musc parameters, constant moment arms, passive onset posture."""

    name: str
    f0: float  # max isometric force, N
    lopt: float  # optimal fibre length, m
    lts: float  # tendon slack length, m (kept for reference: rigid tendon)
    arm: tuple[float, float, float]  # dl/dq for (hip, knee, ankle), m/rad
    slack_deg: tuple[float, float, float]  # posture (hip, knee, ankle) where L = 1

    def normalised_length(self, q: np.ndarray) -> np.ndarray:
        """Normalised fibre length at joint angles q (..., 3) radians."""
        q = np.asarray(q, float)
        return 1.0 + (q - np.radians(self.slack_deg)) @ np.asarray(self.arm) / self.lopt


MUSCLES: tuple[Muscle, ...] = (
    Muscle("hamstrings", 2700.0, 0.109, 0.326, (0.065, -0.030, 0.0), (40.0, 0.0, 0.0)),
    Muscle("bifemsh", 804.0, 0.173, 0.089, (0.0, -0.028, 0.0), (0.0, 10.0, 0.0)),
    Muscle("glut_max", 1944.0, 0.147, 0.127, (0.060, 0.0, 0.0), (45.0, 0.0, 0.0)),
    Muscle("iliopsoas", 2342.0, 0.100, 0.160, (-0.045, 0.0, 0.0), (0.0, 0.0, 0.0)),
    Muscle("rect_fem", 1169.0, 0.114, 0.310, (-0.040, 0.045, 0.0), (0.0, 55.0, 0.0)),
    Muscle("vasti", 5000.0, 0.087, 0.136, (0.0, 0.045, 0.0), (0.0, 70.0, 0.0)),
    Muscle("gastroc", 2500.0, 0.060, 0.390, (0.0, -0.020, 0.050), (0.0, 0.0, 10.0)),
    Muscle("soleus", 5137.0, 0.050, 0.250, (0.0, 0.0, 0.050), (0.0, 0.0, 15.0)),
    Muscle("tib_ant", 3000.0, 0.098, 0.223, (0.0, 0.0, -0.037), (0.0, 0.0, -15.0)),
)


def thelen_passive(L: np.ndarray) -> np.ndarray:
    """Thelen 2003 passive force-length curve (fraction of F0) at normalised length L."""
    L = np.asarray(L, float)
    f = (np.exp(THELEN_KPE * (L - 1.0) / THELEN_E0) - 1.0) / (np.exp(THELEN_KPE) - 1.0)
    return np.where(L > 1.0, f, 0.0)


def mujoco_passive(L: np.ndarray, fpmax: float, lmax: float) -> np.ndarray:
    """MuJoCo's muscle passive force (fraction of F0, positive = pulling) at length L."""
    L = np.asarray(L, float)
    b = 0.5 * (1.0 + lmax)
    quad = 0.5 * fpmax * ((L - 1.0) / (b - 1.0)) ** 2
    lin = fpmax * (0.5 + (L - b) / (b - 1.0))
    return np.where(L <= 1.0, 0.0, np.where(L <= b, quad, lin))


# (fpmax, lmax) of MuJoCo's passive curve on Thelen's over L in [1, 1.6] (least squares on the
# relative error, `passive_fit_cost`). With b = (1 + lmax) / 2 beyond 1.6 the whole fitted range
# lies on the quadratic part, so the fit fixes only fpmax / (b - 1)^2: every lmax >= 2.2 with the
# matching fpmax is optimal. A solver's path picks one point of that ridge, and which one changes
# with the scipy version, so the model ships this one (tests check it is on the optimum).
PASSIVE_FPMAX = 1.2163
PASSIVE_LMAX = 2.2239
PASSIVE_FIT_L = np.linspace(1.0, 1.6, 121)  # the normalised lengths the fit covers


def passive_params() -> tuple[float, float]:
    """(fpmax, lmax) of MuJoCo's passive curve fitted to Thelen's over L in [1, 1.6]."""
    return PASSIVE_FPMAX, PASSIVE_LMAX


def passive_fit_cost(fpmax: float, lmax: float) -> float:
    """Sum of squared relative errors (floor 0.05) of MuJoCo's passive curve against Thelen's over L in [1, 1.6]."""
    target = thelen_passive(PASSIVE_FIT_L)
    return float(np.sum(((mujoco_passive(PASSIVE_FIT_L, fpmax, lmax) - target) / (target + 0.05)) ** 2))


def length_range(m: Muscle) -> tuple[float, float]:
    """Actuator `lengthrange` in fixed-tendon length units (sum c_j q_j, 0 at q = 0).

    MuJoCo: L = r0 + (len - LR0) / L0 with L0 = (LR1 - LR0) / (r1 - r0). Choosing
    L0 = lopt and L(q=0) = L_n0 gives LR0 = (r0 - L_n0) lopt, LR1 = LR0 + (r1 - r0) lopt.
    """
    r0, r1 = OPERATING_RANGE
    ln0 = float(m.normalised_length(np.zeros(3)))
    lr0 = (r0 - ln0) * m.lopt
    return lr0, lr0 + (r1 - r0) * m.lopt
