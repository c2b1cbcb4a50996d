"""The wrist sensor's signal chain (sim2d/sensor.py) against hand-computed values: each stage
(low-pass, bias, noise, saturation at the JR3 ranges) does exactly what it says, alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim2d.sensor import JR3_RANGE, SensorParams, WristSensor

DT = 1e-3
QUIET = dict(noise_std=(0.0, 0.0, 0.0), lowpass_hz=None)


def test_an_ideal_sensor_reports_the_true_wrench_exactly():
    sensor = WristSensor(SensorParams(**QUIET), DT, seed=0)
    for wrench in ((1.5, -20.0, 0.3), (-99.0, 199.0, -6.9), (0.0, 0.0, 0.0)):
        reported, clipped = sensor.read(wrench)
        assert reported.tolist() == list(wrench) and clipped is False


def test_the_bias_is_added_to_every_reading():
    bias = (0.7, -1.3, 0.02)
    sensor = WristSensor(SensorParams(bias=bias, **QUIET), DT, seed=0)
    for wrench in ((0.0, 0.0, 0.0), (10.0, -5.0, 1.0)):
        reported, _ = sensor.read(wrench)
        np.testing.assert_allclose(reported - np.array(wrench), bias, rtol=0, atol=1e-12)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_readings_beyond_the_range_are_clipped_and_flagged(axis):
    """Table 1's ranges (Fy 100 N, Fz 200 N, Mx 7 N m on (fy, fz, mx)): 1 % beyond is reported
    at the range, with the flag; 1 % within is reported as is, without it."""
    sensor = WristSensor(SensorParams(**QUIET), DT, seed=0)
    limit = JR3_RANGE[axis]
    for sign in (1.0, -1.0):
        beyond = [0.0, 0.0, 0.0]
        beyond[axis] = sign * 1.01 * limit
        reported, clipped = sensor.read(beyond)
        assert clipped is True and reported[axis] == sign * limit
        within = [0.0, 0.0, 0.0]
        within[axis] = sign * 0.99 * limit
        reported, clipped = sensor.read(within)
        assert clipped is False and reported[axis] == within[axis]


def test_the_low_pass_is_first_order_at_its_cut_off():
    """A step after a settled start: after n ticks the reading has risen 1 - (1 - a)^n of the step,
    a = 1 - exp(-2 pi f_c dt)."""
    f_c = 500.0
    sensor = WristSensor(SensorParams(noise_std=(0.0, 0.0, 0.0), lowpass_hz=f_c), DT, seed=0)
    assert sensor.read((0.0, 0.0, 0.0))[0].tolist() == [0.0, 0.0, 0.0]  # starts settled
    a = 1.0 - math.exp(-2 * math.pi * f_c * DT)
    for n in range(1, 6):
        reported, _ = sensor.read((10.0, -4.0, 1.0))
        np.testing.assert_allclose(reported, np.array([10.0, -4.0, 1.0]) * (1 - (1 - a) ** n), rtol=1e-12)


def test_the_noise_has_its_standard_deviation_and_depends_on_the_seed_alone():
    std = (0.3, 0.6, 0.01)
    readings = {}
    for seed in (1, 1, 2):
        sensor = WristSensor(SensorParams(noise_std=std, lowpass_hz=None), DT, seed=seed)
        samples = np.array([sensor.read((5.0, -5.0, 0.5))[0] for _ in range(20000)])
        np.testing.assert_allclose(samples.std(axis=0), std, rtol=0.03)
        assert np.all(np.abs(samples.mean(axis=0) - (5.0, -5.0, 0.5)) < 4 * np.array(std) / math.sqrt(20000))
        readings.setdefault(seed, []).append(samples)
    assert np.array_equal(readings[1][0], readings[1][1])
    assert not np.array_equal(readings[1][0], readings[2][0])


@pytest.mark.parametrize("field, value, message", [
    ("noise_std", (-0.1, 0.0, 0.0), "sensor.noise_std must be >= 0"),
    ("range_", (100.0, 0.0, 7.0), "sensor.range_ must be > 0"),
    ("bias", (0.0, math.nan, 0.0), "sensor.bias must be three finite numbers"),
    ("lowpass_hz", 0.0, "sensor.lowpass_hz must be > 0 or None"),
])
def test_impossible_sensor_parameters_are_refused(field, value, message):
    with pytest.raises(ValueError, match=message):
        SensorParams(**{field: value})
