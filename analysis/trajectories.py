"""Desired hand-point trajectories as functions of mission time: position, velocity, acceleration.

The seed's two (eqs. 48-49): linear p_d = [0.7 t, 0.7 t] for 120 s and sine
p_d = [0.5 t, 40 sin(0.02 t)] for 300 s, in NED metres with t = 0 at the mission start.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wire.planner import Reference

ReferenceFn = Callable[[float], Reference]


def linear_reference(t_s: float) -> Reference:
    return Reference(
        p=np.array([0.7 * t_s, 0.7 * t_s]), v=np.array([0.7, 0.7]), a=np.zeros(2)
    )


def sine_reference(t_s: float) -> Reference:
    w = 0.02
    return Reference(
        p=np.array([0.5 * t_s, 40.0 * np.sin(w * t_s)]),
        v=np.array([0.5, 40.0 * w * np.cos(w * t_s)]),
        a=np.array([0.0, -40.0 * w * w * np.sin(w * t_s)]),
    )


def linear_table(t_s: np.ndarray) -> np.ndarray:
    """`linear_reference` at every time of `t_s`, rows (p_x, p_y, v_x, v_y, a_x, a_y)."""
    t = np.asarray(t_s, dtype=float)
    one = np.ones_like(t)
    return np.column_stack((0.7 * t, 0.7 * t, 0.7 * one, 0.7 * one, 0.0 * one, 0.0 * one))


def sine_table(t_s: np.ndarray) -> np.ndarray:
    """`sine_reference` at every time of `t_s`, rows (p_x, p_y, v_x, v_y, a_x, a_y)."""
    w = 0.02
    t = np.asarray(t_s, dtype=float)
    return np.column_stack((0.5 * t, 40.0 * np.sin(w * t), 0.5 * np.ones_like(t),
                            40.0 * w * np.cos(w * t), np.zeros_like(t),
                            -40.0 * w * w * np.sin(w * t)))


@dataclass(frozen=True)
class PaperTrajectory:
    name: str
    reference: ReferenceFn
    duration_s: float
    table: Callable[[np.ndarray], np.ndarray]  # the reference at many times at once


PAPER_TRAJECTORIES = {
    "linear": PaperTrajectory("linear", linear_reference, 120.0, linear_table),
    "sine": PaperTrajectory("sine", sine_reference, 300.0, sine_table),
}
