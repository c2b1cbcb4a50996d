"""The wrist force/torque sensor's signal chain: true wrench in, reported wrench out.

The plant computes the true wrench that the tool exerts on the wrist flange (see ``plant.py``) and
hands it here in the **sensor frame**: origin at the flange, y_s along the tool axis, z_s across it
(the world frame rotated by the tool angle theta, so at theta = 0 the two coincide), moment about
+X. This module models what the JR3 IFS-67M25A25-I40 of the paper's Table 1 adds to it, in order:

1. a first-order low-pass (the sensor's internal filter), cut-off ``lowpass_hz`` (None: none);
2. a constant ``bias`` (an untared offset);
3. white Gaussian noise of standard deviation ``noise_std`` per axis, from a seeded generator;
4. saturation at the measuring ranges: Fy +-100 N, Fz +-200 N, Mx +-7 N m (Table 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contract.vocabulary import JR3_RANGE



@dataclass(frozen=True)
class SensorParams:
    noise_std: tuple[float, float, float] = (0.3, 0.3, 0.01)
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lowpass_hz: float | None = 500.0
    range_: tuple[float, float, float] = JR3_RANGE

    def __post_init__(self) -> None:
        for name in ("noise_std", "bias", "range_"):
            values = getattr(self, name)
            if len(values) != 3 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
                raise ValueError(f"sensor.{name} must be three finite numbers, got {values!r}")
        if any(v < 0 for v in self.noise_std):
            raise ValueError(f"sensor.noise_std must be >= 0, got {self.noise_std!r}")
        if any(v <= 0 for v in self.range_):
            raise ValueError(f"sensor.range_ must be > 0, got {self.range_!r}")
        if self.lowpass_hz is not None and not (math.isfinite(self.lowpass_hz) and self.lowpass_hz > 0):
            raise ValueError(f"sensor.lowpass_hz must be > 0 or None, got {self.lowpass_hz!r}")


class WristSensor:
    """Samples the sensor once per control tick of ``dt`` seconds.

    ``read(true_wrench)`` takes the true flange wrench in the sensor frame (fy, fz, mx) and returns
    ``(reported, saturated)``: the wrench as the sensor reports it and whether any axis clipped.
    Noise is drawn in blocks from one seeded generator, so a trial's noise depends only on its seed.
    """

    _BLOCK = 1024

    def __init__(self, params: SensorParams, dt: float, seed: int) -> None:
        self.params = params
        self._alpha = 1.0 if params.lowpass_hz is None else 1.0 - math.exp(-2 * math.pi * params.lowpass_hz * dt)
        self._rng = np.random.default_rng(seed)
        self._noise = np.empty((0, 3))
        self._next = 0
        self._filtered: tuple[float, float, float] | None = None

    def _draw_noise(self) -> list[float]:
        if self._next == len(self._noise):
            self._noise = (self._rng.standard_normal((self._BLOCK, 3)) * self.params.noise_std).tolist()
            self._next = 0
        sample = self._noise[self._next]
        self._next += 1
        return sample

    def read(self, true_wrench) -> tuple[np.ndarray, bool]:
        w0, w1, w2 = true_wrench
        if self._filtered is None:
            f0, f1, f2 = float(w0), float(w1), float(w2)  # the filter starts settled
        else:
            a, (f0, f1, f2) = self._alpha, self._filtered
            f0, f1, f2 = f0 + a * (w0 - f0), f1 + a * (w1 - f1), f2 + a * (w2 - f2)
        self._filtered = (f0, f1, f2)
        (n0, n1, n2), (b0, b1, b2), (l0, l1, l2) = self._draw_noise(), self.params.bias, self.params.range_
        r0, r1, r2 = f0 + b0 + n0, f1 + b1 + n1, f2 + b2 + n2
        c0, c1, c2 = min(max(r0, -l0), l0), min(max(r1, -l1), l1), min(max(r2, -l2), l2)
        return np.array([c0, c1, c2]), c0 != r0 or c1 != r1 or c2 != r2
