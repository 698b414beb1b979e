"""Signal half of the vibration study (section 8.2): synthetic records with known frequency and damping.

The truth of each record is its closed form: a viscously damped mode tapped at t0 rings as
a e^{-sigma (t - t0)} sin(omega_d (t - t0)), sigma = zeta omega_n, omega_d = omega_n sqrt(1 - zeta^2); the
magnitude of its Fourier transform peaks at omega_n sqrt(1 - 2 zeta^2). Tolerances: the requirement's, half the
FFT bin of the record (0.05 Hz for 10 s) on the frequency, 10 % on zeta.
"""
import math

import numpy as np
import pytest

from handarm_ros.core.errors import SignalError
from handarm_ros.core.vibration import (
    analyse,
    dominant,
    find_taps,
    resample_uniform,
    sampling_rate,
)

FS = 1000.0
T = np.arange(0.0, 10.0, 1.0 / FS)  # the thesis' record: 10 s at 1000 Hz
HALF_BIN = 0.5 * FS / T.size  # 0.05 Hz


def tapped(f_d=24.2, zeta=0.02, taps=(0.5, 2.6, 4.4, 6.9, 8.3), amps=(1.0, 0.6, 1.3, 0.8, 1.0), hum=0.0,
           noise=0.0, second=None, seed=0):
    rng = np.random.default_rng(seed)
    wd = 2 * math.pi * f_d
    wn = wd / math.sqrt(1 - zeta**2)
    x = np.zeros_like(T)
    for t0, a in zip(taps, amps, strict=True):
        m = t0 <= T
        tt = T[m] - t0
        x[m] += a * np.exp(-zeta * wn * tt) * np.sin(wd * tt)
        if second is not None:
            f2, z2, a2 = second
            w2 = 2 * math.pi * f2
            x[m] += a * a2 * np.exp(-z2 * w2 * tt) * np.sin(w2 * tt)
    x += hum * np.sin(2 * math.pi * 50.0 * T + 0.3) + noise * rng.standard_normal(T.size)
    return x + 0.5 + 0.1 * T  # offset and drift: the detrending's job


def spectral_peak(f_d, zeta):
    return f_d / math.sqrt(1 - zeta**2) * math.sqrt(1 - 2 * zeta**2)


def test_five_taps_with_noise_and_mains_hum_24_2_hz():
    x = tapped(hum=0.3, noise=0.02)
    m = analyse(x, FS)
    assert m.resolution == pytest.approx(0.1)
    assert abs(m.frequency - 24.2) < HALF_BIN
    assert abs(m.frequency - spectral_peak(24.2, 0.02)) < 0.2 * HALF_BIN  # 0.01 Hz: the interpolation's own error
    assert len(m.taps) == 5
    np.testing.assert_allclose([tp.start for tp in m.taps], [0.5, 2.6, 4.4, 6.9, 8.3], atol=0.12)
    assert m.damping == pytest.approx(0.02, rel=0.10)
    assert all(abs(tp.damping - 0.02) < 0.002 for tp in m.taps)
    # the hum is a stationary line, listed, never taken for a mode
    assert [round(p.frequency, 1) for p in m.steady_lines] == [50.0]
    assert m.next_peaks == ()
    assert m.confidence > 0.8


@pytest.mark.parametrize("f_d,zeta", [(24.2, 0.005), (24.23, 0.01), (24.27, 0.03), (13.37, 0.02), (87.05, 0.01)])
def test_frequency_within_half_a_bin_and_damping_within_10_percent(f_d, zeta):
    x = tapped(f_d=f_d, zeta=zeta, hum=0.2, noise=0.01, seed=int(f_d * 100))
    m = analyse(x, FS)
    assert abs(m.frequency - f_d) < HALF_BIN, m.frequency
    assert m.damping == pytest.approx(zeta, rel=0.10)


def test_a_single_tap_and_a_second_mode():
    x = tapped(taps=(1.0,), amps=(1.0,), second=(61.3, 0.01, 0.4), noise=0.01)
    m = analyse(x, FS)
    assert len(m.taps) == 1
    assert abs(m.frequency - 24.2) < HALF_BIN
    assert m.damping == pytest.approx(0.02, rel=0.10)
    assert len(m.next_peaks) == 1 and abs(m.next_peaks[0].frequency - 61.3) < 2 * HALF_BIN


def test_tap_detection_counts_taps_and_ignores_hum_beats():
    x = tapped(hum=0.5) - 0.5 - 0.1 * T
    assert len(find_taps(x, FS)) == 5
    steady = 0.5 * np.sin(2 * math.pi * 50.0 * T) + 0.3 * np.sin(2 * math.pi * 24.2 * T)
    assert find_taps(steady, FS) == []


@pytest.mark.parametrize("f", [10.0, 24.2, 24.237, 33.333, 120.41])
def test_stationary_sine_hann_interpolation(f):
    # no taps: the Hann window; off-bin frequencies land within a tenth of a bin
    x = np.sin(2 * math.pi * f * T + 1.0) + 0.01 * np.random.default_rng(3).standard_normal(T.size)
    assert find_taps(x, FS) == []
    fd, conf = dominant(x, FS)
    assert abs(fd - f) < 0.1 * 2 * HALF_BIN
    assert conf > 0.99


def test_dominant_never_raises():
    assert dominant(np.zeros(100), FS)[1] == 0.0
    assert math.isnan(dominant([1.0, 2.0], FS)[0])
    assert math.isnan(dominant(np.full(100, np.nan), FS)[0])


def test_bad_signals_are_refused_with_the_reason():
    with pytest.raises(SignalError, match="constant"):
        analyse(np.ones(1000), FS)
    with pytest.raises(SignalError, match="not finite"):
        analyse(np.r_[np.zeros(999), np.nan], FS)
    with pytest.raises(SignalError, match="at least 64"):
        analyse(np.zeros(10), FS)
    with pytest.raises(SignalError, match="stationary lines"):
        analyse(np.sin(2 * math.pi * 50 * T) + 1e-3 * np.random.default_rng(0).standard_normal(T.size), FS)
    with pytest.raises(SignalError, match="not uniformly sampled"):
        sampling_rate(np.r_[np.arange(100) * 1e-3, 0.2])
    with pytest.raises(SignalError, match="does not increase"):
        sampling_rate(np.zeros(100))


def test_resampling_of_jittered_stamps_keeps_the_frequency():
    rng = np.random.default_rng(5)
    t = np.sort(T + rng.uniform(-2e-4, 2e-4, T.size))
    x = tapped()
    tu, xu = resample_uniform(t, x)
    fs = sampling_rate(tu)
    assert fs == pytest.approx(FS, rel=1e-3)
    assert abs(analyse(xu, fs).frequency - 24.2) < HALF_BIN


def test_peak_interpolation_stays_within_half_a_bin_and_the_grid_is_bounded():
    from handarm_ros.core.vibration import interpolate_peak

    # bin 2 is the band's largest but not a local maximum (bin 1, below fmin, is larger): the
    # parabola's vertex would be far outside; the bin itself is returned (found by the node fuzzer:
    # a negative frequency)
    mag = np.array([1.0, 10.0, 9.999999, 1e-3, 1e-3])
    assert interpolate_peak(mag, 2) == (2.0, pytest.approx(9.999999))
    # a true local maximum: the vertex of the parabola through the log magnitudes, closed form
    mag = np.exp(-0.5 * (np.arange(7) - 3.3) ** 2)  # a Gaussian: its log is a parabola, vertex 3.3
    kf, m = interpolate_peak(mag, 3)
    assert kf == pytest.approx(3.3, abs=1e-12) and m == pytest.approx(1.0, abs=1e-12)
    t = np.concatenate([np.arange(20) * 1e-9, [2.0]])  # 1 ns apart and one 2 s later
    with pytest.raises(SignalError, match="too irregular"):
        resample_uniform(t, np.zeros(t.size), max_points=4 * t.size + 16)


def test_a_broad_peak_at_the_band_edge_is_not_fitted_outside_its_bins():
    """A broad peak at bin 1 whose log parabola tops 2 bins to its left (below bin 0): the fit over
    the bins 1..7 has no top inside them, so the three-bin parabola is kept. The vertex was accepted
    when within half the fitted span of k, not of the fitted bins, and gave a negative frequency
    (-1 bin; vibration_monitor published -1.55 Hz under the fuzz bench)."""
    from handarm_ros.core.vibration import WIDE_PEAK_BINS, interpolate_peak

    i = np.arange(64, dtype=float)
    mag = np.exp(-(((i + 1) / 30.0) ** 2))
    mag[0] = 0.99 * mag[1]
    half = mag[1] / np.sqrt(2.0)
    assert np.flatnonzero(mag >= half)[-1] - 1 >= WIDE_PEAK_BINS  # the broad-peak branch is taken
    kf, m = interpolate_peak(mag, 1)
    a, b, c = np.log(mag[:3])  # the three-bin parabola, by hand
    p = 0.5 * (a - c) / (a - 2 * b + c)
    assert kf == pytest.approx(1 + p, abs=1e-12) and 1.0 < kf < 1.5
    assert m == pytest.approx(np.exp(b - 0.25 * (a - c) * p), rel=1e-12)
