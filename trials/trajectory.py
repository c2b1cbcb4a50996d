"""Desired-trajectory primitives: smooth segments in task space, sampled as (X_d, Xd', Xd'')."""

from __future__ import annotations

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
