"""Random rotations and a demonstrated turn, for the quaternion and SO(3) DMP tests."""

from __future__ import annotations

import numpy as np

from dmpctl.dmp.lie import (
    qexp,
    qmul,
    qnormalize,
)


def random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    return qnormalize(rng.normal(size=(n, 4)))


def random_rotvec(rng: np.random.Generator, angle: float) -> np.ndarray:
    a = rng.normal(size=3)
    return a / np.linalg.norm(a) * angle


def demo(seed: int = 0, T: float = 2.0, rate: float = 100.0, flip: bool = True, turn: float = 1.5):
    """A smooth demonstration: a minimum-jerk rotation of ``turn`` rad whose axis swings (a sideways bump),
    recorded with random q/-q signs as a sensor would return them."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(T * rate)) + 1) / rate
    s = t / T
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    qa = random_quats(rng, 1)[0]
    r_total = random_rotvec(rng, turn)
    side = np.cross(r_total, rng.normal(size=3))
    side *= 0.4 / np.linalg.norm(side)
    r = mj[:, None] * r_total + np.sin(np.pi * mj)[:, None] * side
    Q = qmul(qexp(0.5 * r), qa)
    if flip:
        Q = Q * np.where(rng.random(len(t)) < 0.3, -1.0, 1.0)[:, None]
    return t, Q
