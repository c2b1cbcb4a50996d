"""Desired-trajectory primitives: smooth segments in task space, sampled as (X_d, Xd', Xd'')."""

from __future__ import annotations

import math

import numpy as np


def minimum_jerk(x0: np.ndarray, x1: np.ndarray, duration_s: float, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The minimum-jerk move from ``x0`` (at t = 0) to ``x1`` (at ``duration_s``), at rest at both
    ends: s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = t / duration. Before 0 it holds x0, after the
    end x1. Returns position, velocity and acceleration."""
    x0, x1 = np.asarray(x0, dtype=float), np.asarray(x1, dtype=float)
    if duration_s <= 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
    delta = x1 - x0
    if t <= 0:
        return x0.copy(), np.zeros_like(x0), np.zeros_like(x0)
    if t >= duration_s:
        return x1.copy(), np.zeros_like(x0), np.zeros_like(x0)
    tau = t / duration_s
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2 / duration_s
    dds = 60 * tau * (1 - 3 * tau + 2 * tau**2) / duration_s**2
    return x0 + s * delta, ds * delta, dds * delta


def cruise_distance(distance_m: float, speed_mps: float, ramp_s: float, t: float) -> tuple[float, float, float]:
    """Travel along a line: speed ramps up over ``ramp_s`` as a raised cosine, cruises at
    ``speed_mps`` and ramps down to stop after ``distance_m``. Returns (s, s', s'') at time t."""
    _check_cruise(distance_m, speed_mps, ramp_s)
    ramp_distance = speed_mps * ramp_s / 2
    cruise_s = distance_m / speed_mps - ramp_s
    end_s = cruise_s + 2 * ramp_s
    w = math.pi / ramp_s
    if t <= 0:
        return 0.0, 0.0, 0.0
    if t < ramp_s:  # v = V/2 (1 - cos(w t))
        return (speed_mps / 2) * (t - math.sin(w * t) / w), (speed_mps / 2) * (1 - math.cos(w * t)), (speed_mps / 2) * w * math.sin(w * t)
    if t < ramp_s + cruise_s:
        return ramp_distance + speed_mps * (t - ramp_s), speed_mps, 0.0
    if t < end_s:
        u = t - ramp_s - cruise_s  # v = V/2 (1 + cos(w u))
        s = ramp_distance + speed_mps * cruise_s + (speed_mps / 2) * (u + math.sin(w * u) / w)
        return s, (speed_mps / 2) * (1 + math.cos(w * u)), -(speed_mps / 2) * w * math.sin(w * u)
    return distance_m, 0.0, 0.0


def _check_cruise(distance_m: float, speed_mps: float, ramp_s: float) -> None:
    if not (distance_m > 0 and speed_mps > 0 and ramp_s > 0):
        raise ValueError(f"cruise needs distance, speed and ramp > 0, got {distance_m!r}, {speed_mps!r}, {ramp_s!r}")
    if distance_m < speed_mps * ramp_s:
        raise ValueError(f"speed_mps {speed_mps:g} cannot be reached on a {distance_m * 1000:.3g} mm path with "
                         f"{ramp_s:g} s ramps (needs >= {speed_mps * ramp_s * 1000:.3g} mm): lower speed_mps or "
                         "lengthen the path (approach_mm, press_mm)")


def cruise_duration(distance_m: float, speed_mps: float, ramp_s: float) -> float:
    """How long the cruise of ``cruise_distance`` takes; ValueError if it is not feasible."""
    _check_cruise(distance_m, speed_mps, ramp_s)
    return distance_m / speed_mps + ramp_s
