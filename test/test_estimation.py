"""The acceleration estimator of measured states, against closed forms."""
import math

import numpy as np
import pytest

from handarm_ros.core.estimation import AccelerationEstimator


def test_raw_difference_is_exact_for_constant_acceleration():
    # qd = a t: the backward difference is exact, whatever the (irregular) spacing
    est = AccelerationEstimator(2, cutoff_hz=math.inf)
    a = np.array([3.0, -0.05])
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(5e-4, 2e-3, 50))
    outs = [est.update(tk, a * tk) for tk in t]
    np.testing.assert_allclose(outs[1:], np.tile(a, (49, 1)), rtol=1e-9)
    assert np.all(outs[0] == 0.0)


def test_filter_converges_with_its_time_constant():
    # step in acceleration: after k samples the estimate is 1 - (1 - alpha)^k of it
    fc, dt = 50.0, 1e-3
    est = AccelerationEstimator(1, cutoff_hz=fc)
    alpha = 1 - math.exp(-2 * math.pi * fc * dt)
    est.update(0.0, [0.0])
    for k in range(1, 21):
        got = est.update(k * dt, [2.0 * k * dt])[0]
        assert got == pytest.approx(2.0 * (1 - (1 - alpha) ** k), rel=1e-9)


def test_sine_response_equals_the_discrete_closed_form():
    # qd = sin(w t) at spacing dt: the raw difference is exactly (2/dt) sin(w dt/2) cos(w (t - dt/2)), and the
    # recursion is the filter H(z) = alpha / (1 - (1 - alpha) z^-1); in steady state the estimate is that
    # sinusoid times H(e^{i w dt}). Within 1 % of w cos(w t) too: the continuous first-order lag it stands for.
    fc, dt, f = 50.0, 1e-3, 5.0
    w = 2 * math.pi * f
    alpha = 1 - math.exp(-2 * math.pi * fc * dt)
    est = AccelerationEstimator(1, cutoff_hz=fc)
    t = np.arange(0, 2.0, dt)
    a = np.array([est.update(tk, [math.sin(w * tk)])[0] for tk in t])
    h = alpha / (1 - (1 - alpha) * np.exp(-1j * w * dt))
    raw = 2 / dt * math.sin(w * dt / 2) * np.exp(1j * w * (t - dt / 2))
    expect = (raw * h).real
    tail = t > 0.5  # transient gone: (1 - alpha)^500 ~ 1e-69
    assert np.max(np.abs(a[tail] - expect[tail])) < 1e-9 * w
    tau = 1 / (2 * math.pi * fc)
    lagged = w / math.hypot(1, w * tau) * np.cos(w * t - math.atan(w * tau))
    assert np.max(np.abs(a[tail] - lagged[tail])) < 0.02 * w


def test_refuses_time_going_backwards_and_restarts_after_a_gap():
    est = AccelerationEstimator(1, cutoff_hz=math.inf, max_gap=0.1)
    est.update(1.0, [0.0])
    with pytest.raises(ValueError, match="does not follow"):
        est.update(1.0, [1.0])
    assert est.update(1.001, [0.001])[0] == pytest.approx(1.0)
    assert est.update(2.0, [5.0])[0] == 0.0  # gap: restart, no spurious spike


@pytest.mark.parametrize("kw", [dict(cutoff_hz=0.0), dict(cutoff_hz=-1), dict(max_gap=0.0)])
def test_bad_settings_are_refused(kw):
    with pytest.raises(ValueError):
        AccelerationEstimator(3, **kw)
