"""Rigid-body mass properties: merge point masses / bodies with the parallel-axis theorem.

The sagittal model merges several OpenSim segments (pelvis + torso, talus + calcn + toes)
and the exoskeleton links into single MuJoCo bodies; this module computes the combined
mass, centre of mass and full inertia tensor about that COM, in the body frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np


@dataclass(frozen=True)
class MassPart:
    """A rigid part: mass (kg), COM in the body frame (m), inertia about its own COM (3x3)."""

    name: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]  # principal moments along the body axes (products 0)


def combine(parts: Iterable[MassPart]) -> tuple[float, np.ndarray, np.ndarray]:
    """Combined (mass, com (3,), inertia (3,3) about the combined COM) of `parts`."""
    parts = list(parts)
    mass = float(sum(p.mass for p in parts))
    if mass <= 0:
        raise ValueError("combine: total mass must be positive")
    com = sum(p.mass * np.asarray(p.com, float) for p in parts) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        d = np.asarray(p.com, float) - com
        # parallel-axis theorem: I_c = I_p + m (|d|^2 E - d d^T)
        inertia += np.diag(p.inertia) + p.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


def box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal moments of a solid box of full side lengths `size` (x, y, z)."""
    a, b, c = size
    return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)


def rod_inertia(mass: float, length: float, radius: float = 0.02) -> tuple[float, float, float]:
    """Principal moments of a solid cylinder along z (an exoskeleton upright)."""
    trans = mass * (3 * radius * radius + length * length) / 12
    return (trans, trans, mass * radius * radius / 2)


def fullinertia(inertia: np.ndarray) -> list[float]:
    """MuJoCo `fullinertia` order (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)."""
    i = inertia
    return [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
