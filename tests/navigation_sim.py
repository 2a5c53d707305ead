"""A truth and its sensor samples for the navigation tests, simulated with the filter's own model
and the process noise its tuning declares (the textbook setting of a NEES check): truth
s[k+1] = transition(s[k], f[k]) + w[k], w ~ N(0, Q); heading and gyro every step, DVL every
`dvl_every` steps, a fix every `fix_every` steps arriving `fix_delay_steps` late, each with the
noise the tuning (or the fix) declares. The force is a known slow sine in surge and yaw."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.navigation.measurements import predicted
from autopilot.navigation.model import transition
from autopilot.navigation.tuning import NavTuning, process_noise
from wire.dynamics import PlantConsts
from wire.sensor_samples import DvlSample, HeadingSample, PositionFix, SensorSample


@dataclass(frozen=True)
class SimPlan:
    steps: int = 200
    dt_s: float = 0.1
    dvl_every: int = 2
    fix_every: int = 10
    fix_delay_steps: int = 10
    fix_sigma_m: float = 0.5
    surge_force_N: float = 1.0
    yaw_moment_Nm: float = 0.3


def force_at(k: int, plan: SimPlan) -> np.ndarray:
    t = k * plan.dt_s
    return np.array([plan.surge_force_N * (1.0 + 0.5 * math.sin(0.2 * t)),
                     plan.yaw_moment_Nm * math.sin(0.15 * t)])


def simulate(
    s0: np.ndarray, consts: PlantConsts, tuning: NavTuning, plan: SimPlan,
    rng: np.random.Generator,
) -> tuple[np.ndarray, list[list[SensorSample]]]:
    """(truth [steps + 1, 9], the samples arriving at each step 0..steps)."""
    Q = process_noise(tuning, plan.dt_s)
    q_sd = np.sqrt(np.diag(Q))
    truth = np.empty((plan.steps + 1, len(s0)))
    truth[0] = s0
    arrivals: list[list[SensorSample]] = [[] for _ in range(plan.steps + 1)]
    for k in range(plan.steps + 1):
        s, t = truth[k], k * plan.dt_s
        h, _ = predicted("heading", s)
        yaw, rate = h + rng.standard_normal(2) * (tuning.sigma_yaw_rad,
                                                  tuning.sigma_yaw_rate_rad_s)
        arrivals[k].append(HeadingSample(t, math.atan2(math.sin(yaw), math.cos(yaw)), rate))
        if k % plan.dvl_every == 0:
            g = predicted("dvl", s)[0] + rng.standard_normal(2) * tuning.sigma_dvl_m_s
            arrivals[k].append(DvlSample(t, float(g[0]), float(g[1])))
        if k % plan.fix_every == 0 and k + plan.fix_delay_steps <= plan.steps:
            p = s[:2] + rng.standard_normal(2) * plan.fix_sigma_m
            arrivals[k + plan.fix_delay_steps].append(
                PositionFix(t, float(p[0]), float(p[1]), plan.fix_sigma_m))
        if k < plan.steps:
            truth[k + 1] = transition(s, force_at(k, plan), plan.dt_s, consts) + (
                q_sd * rng.standard_normal(len(s0)))
    return truth, arrivals
