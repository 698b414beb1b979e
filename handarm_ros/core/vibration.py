"""Natural frequencies and damping from a measured vibration signal (section 8.2).

The experiment of section 8.2 taps finger 1 several times, records the laser
vibrometer's velocity 10 s at 1000 Hz and reads the first natural frequency
off the FFT's sharpest peak (24.2 Hz). This module does that job, and says how
sure it is:

* **Detrending.** The mean and a straight line are removed from the record
  (and the mean from each tap's segment), then a zero-phase high-pass
  (Butterworth, order 4 run forwards and backwards: 8th-order slope, no phase)
  at half ``fmin`` (:data:`HIGHPASS_FRACTION`) removes what a line does not:
  a slow wander of the support (0.07 Hz is cut by 1e-7), which would
  otherwise leak through the taps' rectangular starts into the low bins and
  be taken for the first mode.
* **Taps.** The signal's envelope (Hilbert transform) rises sharply at each
  tap; onsets are found with a hysteresis on that envelope (up through
  ``onset`` of the record's peak above its quiet floor, re-armed once it fell
  back below half that), each tap's segment runs to the next onset.
* **Window.** A tap's response is a transient that dies out inside its
  segment: it is analysed with a rectangular start (the tap is the start) and a
  cosine taper on the last 20 %, zero-padded to a common length; the power
  spectra of the taps are averaged (the thesis' five measurements per place).
  A record with no taps (a stationary signal, the live monitor's window) gets a
  Hann window over its whole length.
* **Peak interpolation.** The peak bin and its two neighbours of the
  log-magnitude spectrum are fitted by a parabola, whose vertex gives the
  frequency between bins (exact for a Gaussian peak; for the Hann window's
  main lobe and for the averaged taps' resonance the bias stays below a tenth
  of a bin, the tests measure it).
* **Stationary lines.** Mains hum and other steady sinusoids do not decay
  after a tap. A peak whose short-time amplitude (STFT, 1 s segments) keeps
  more than ``steady`` (0.7) of its maximum over 90 % of the record is
  reported as a stationary line, not as a mode (a mode of zeta = 0.005 tapped
  every 2 s keeps 0.3, 50 Hz hum 0.98).
* **Damping.** Around the first frequency the signal is band-passed
  (zero-phase Butterworth), its envelope's logarithm is fitted by a line over
  the decay of each tap: slope -sigma, and zeta = sigma / sqrt(sigma^2 +
  omega_d^2) (a viscously damped mode's response is e^{-sigma t} sin(omega_d t)).
* **Confidence** in [0, 1]: 1 - floor / peak of the averaged magnitude
  spectrum (the floor is its median over the band), times the agreement of the
  taps (1 / (1 + spread / resolution)) when there are several.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import signal as sps

from .errors import SignalError


# The drift high-pass corner, as a fraction of the lowest frequency searched.
HIGHPASS_FRACTION = 0.5
# Below this confidence the answer is said to be doubtful on its first line (the
# vibration monitor's default min_confidence).
LOW_CONFIDENCE = 0.5
# Time stamps that jitter by less than this fraction of the median step (RMS) and never
# leave a gap of more than MAX_GAP steps are resampled on a uniform grid; beyond,
# the record is not a sampled signal an FFT can read.
MAX_JITTER = 0.25
MAX_GAP = 5.0


def highpass(x: np.ndarray, fs: float, fc: float) -> np.ndarray:
    """x with what lies below fc removed: zero-phase Butterworth (order 4, forwards and backwards),
    the record extended by its odd reflection so that the filter's start-up falls outside it."""
    if not (fc > 0 and fc < 0.5 * fs):
        return x
    sos = sps.butter(4, fc / (0.5 * fs), btype="highpass", output="sos")
    pad = min(x.size - 1, int(3 * fs / fc))
    return sps.sosfiltfilt(sos, x, padtype="odd", padlen=pad)


def uniform_record(t: npt.ArrayLike, x: npt.ArrayLike,
                   unit: str = "data row") -> tuple[np.ndarray, np.ndarray, str | None]:
    """(t, x, note) on a uniform grid, or a SignalError: time that goes back or repeats is refused
    (``unit`` 1-based names where), jitter under MAX_JITTER of the step is resampled linearly at the
    median step (the note says so), irregular sampling is refused."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.size < 2:
        raise SignalError(f"need at least 64 samples, got {t.size}")
    if not np.all(np.isfinite(t)):
        k = int(np.argmax(~np.isfinite(t)))
        raise SignalError(f"{unit} {k + 1}: the time is not finite")
    dt = np.diff(t)
    if np.any(dt < 0):
        k = int(np.argmax(dt < 0))
        raise SignalError(f"the time goes back at {unit} {k + 2} (t = {t[k + 1]:.9g} s after {t[k]:.9g} s): "
                          f"sort the record")
    if np.any(dt == 0):
        k = int(np.argmax(dt == 0))
        raise SignalError(f"{unit} {k + 2} repeats t = {t[k]:.9g} s: each time may appear once")
    step = float(np.median(dt))
    jitter = float(np.sqrt(np.mean((dt - step) ** 2))) / step
    gap = float(dt.max()) / step
    if jitter > MAX_JITTER or gap > MAX_GAP:
        raise SignalError(f"not uniformly sampled: the steps scatter by {100 * jitter:.0f} % RMS of the median "
                          f"{step:.6g} s, the longest is {gap:.3g} steps (at most {100 * MAX_JITTER:.0f} % and "
                          f"{MAX_GAP:g} steps can be resampled): resample it at a uniform rate first")
    if np.all(np.abs(dt - step) <= 1e-6 * step):
        return t, x, None
    grid, xu = resample_uniform(t, x)
    return grid, xu, (f"resampled linearly on a uniform grid at the median step {step:.6g} s (the stamps "
                      f"jitter by {100 * jitter:.2g} % RMS, the longest step is {gap:.3g} steps)")


@dataclass(frozen=True)
class Peak:
    frequency: float  # Hz, interpolated
    magnitude: float  # averaged spectrum's magnitude at the peak
    steady: bool  # a stationary line (hum), not a decaying mode


@dataclass(frozen=True)
class Tap:
    start: float  # s, onset
    end: float  # s, end of its segment
    frequency: float  # Hz, peak of this tap's own spectrum (nan if none)
    damping: float  # zeta from this tap's decay (nan where the decay cannot be fitted)


@dataclass(frozen=True)
class Modal:
    """What the signal says: the first natural frequency and its company."""

    frequency: float  # Hz, first natural frequency (interpolated peak of the averaged spectrum)
    resolution: float  # Hz, the FFT's bin width over one analysed segment
    confidence: float  # 0 ... 1
    damping: float  # zeta, mean over the taps whose decay could be fitted (nan if none)
    damping_spread: float  # standard deviation of zeta over the taps (0 with one)
    peaks: tuple[Peak, ...]  # every significant peak, ascending frequency, the first one included
    taps: tuple[Tap, ...]
    fs: float  # Hz, sampling rate
    freqs: np.ndarray = field(repr=False)  # the averaged spectrum, for plots
    spectrum: np.ndarray = field(repr=False)

    @property
    def next_peaks(self) -> tuple[Peak, ...]:
        return tuple(p for p in self.peaks if not p.steady and p.frequency > self.frequency)

    @property
    def steady_lines(self) -> tuple[Peak, ...]:
        return tuple(p for p in self.peaks if p.steady)


def sampling_rate(t: npt.ArrayLike) -> float:
    """Rate of a uniformly sampled time column; refuses gaps and jitter over 1 % of a step."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 16:
        raise SignalError(f"need at least 16 samples, got {t.size}")
    if not np.all(np.isfinite(t)):
        raise SignalError("time column has non-finite values")
    dt = np.diff(t)
    step = float(np.median(dt))
    if step <= 0:
        raise SignalError("time does not increase")
    if np.any(np.abs(dt - step) > 0.01 * step + 1e-12):
        k = int(np.argmax(np.abs(dt - step)))
        raise SignalError(f"not uniformly sampled: step {dt[k]:.6g} s at t = {t[k]:.6g} s against {step:.6g} s "
                          "(resample it first)")
    return 1.0 / step


def resample_uniform(t: np.ndarray, x: np.ndarray, max_points: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of (t, x) on a uniform grid at the median step: what a bag's
    jittery stamps need before an FFT. ``max_points``: a SignalError instead of a grid longer than
    that (stamps a nanosecond apart around one far off would ask for billions of points)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    order = np.argsort(t, kind="stable")
    t, x = t[order], x[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, x = t[keep], x[keep]
    if t.size < 16:
        raise SignalError(f"need at least 16 distinct samples, got {t.size}")
    step = float(np.median(np.diff(t)))
    n = (t[-1] - t[0]) / step + 1
    if max_points is not None and n > max_points:
        raise SignalError(f"the stamps are too irregular: a uniform grid at their median step {step:.3g} s "
                          f"would have {n:.3g} points for {t.size} samples")
    grid = t[0] + step * np.arange(int(np.floor((t[-1] - t[0]) / step)) + 1)
    return grid, np.interp(grid, t, x)


MAX_PADDED = 2**22  # FFT length up to which a record is zero-padded 4x (64 MB of complex spectrum)


def padded(n: int) -> int:
    """FFT length for n samples: 4x zero padding (smooth lobes for the parabola), rounded up to a power of
    two, but no padding beyond MAX_PADDED: memory stays bounded whatever the record's length."""
    four = int(2 ** np.ceil(np.log2(4 * n)))
    return four if four <= MAX_PADDED else int(2 ** np.ceil(np.log2(n)))


# A peak whose half-power region spans this many bins or more is fitted over it, not by three bins.
WIDE_PEAK_BINS = 8


def interpolate_peak(mag: np.ndarray, k: int) -> tuple[float, float]:
    """(fractional bin, magnitude) of the peak at bin k: the parabola through the log magnitudes of
    bins k-1, k, k+1; for a broad peak (a damped mode of zeta ~0.02 or more over a tap's segment,
    a half-power region of WIDE_PEAK_BINS or more) the least-squares parabola over the central half
    of that region, which averages the noise that moves its top bins (at zeta 0.05 and the tests'
    noise: 0.1 Hz by three bins, 0.025 Hz so)."""
    if k <= 0 or k >= mag.size - 1:
        return float(k), float(mag[k])
    a, b, c = np.log(np.maximum(mag[k - 1:k + 2], 1e-300))
    den = a - 2 * b + c
    if den >= 0 or b < a or b < c:  # no vertex within half a bin: k is not a local maximum
        return float(k), float(mag[k])
    p = 0.5 * (a - c) / den
    out = (k + p, float(np.exp(b - 0.25 * (a - c) * p)))
    half = mag[k] / np.sqrt(2.0)
    lo = hi = k
    while lo > 1 and mag[lo - 1] >= half:
        lo -= 1
    while hi < mag.size - 2 and mag[hi + 1] >= half:
        hi += 1
    if hi - lo < WIDE_PEAK_BINS:
        return out
    idx = np.arange(k - (k - lo) // 2, k + (hi - k) // 2 + 1)
    coef = np.polyfit(idx - k, np.log(np.maximum(mag[idx], 1e-300)), 2)
    vertex = -coef[1] / (2.0 * coef[0]) if coef[0] < 0 else np.inf
    if not idx[0] - k <= vertex <= idx[-1] - k:  # no top inside the fitted bins: keep three bins'
        return out
    return k + float(vertex), float(np.exp(np.polyval(coef, vertex)))


def _envelope(x: np.ndarray, fs: float, smooth: float = 0.05) -> np.ndarray:
    """Hilbert envelope, moving mean over ``smooth`` s: a tap's response beating with hum (24 against 50 Hz
    beat at 26 Hz) would otherwise look like a train of taps."""
    env = np.abs(sps.hilbert(x))
    n = max(1, round(smooth * fs))
    return np.convolve(env, np.ones(n) / n, mode="same")


def find_taps(x: np.ndarray, fs: float, onset: float = 0.3, min_gap: float = 0.2,
              rise: float = 0.05) -> list[tuple[int, int]]:
    """Segments (start, end) of the taps in a detrended record; [] if it looks stationary.

    A tap is a rise of the smoothed envelope by more than ``onset`` of its range (max - 20th percentile)
    within ``rise`` s; a decay never rises, hum and noise keep it flat. Taps closer than ``min_gap`` s are one.
    """
    env = _envelope(x, fs, rise)
    floor = float(np.percentile(env, 20))
    top = float(env.max())
    w = max(1, round(rise * fs))
    if top <= 2 * floor or env.size <= 2 * w:  # nothing stands out of the steady part: a stationary record
        return []
    jump = np.zeros(env.size)
    jump[w:] = env[w:] - env[:-w]
    hits = np.flatnonzero(jump > onset * (top - floor))
    starts: list[int] = []
    last = -np.inf
    for i in hits:
        if i - last > min_gap * fs:
            starts.append(max(0, int(i) - 2 * w))  # the envelope rose over the last w; smoothing spread it by w
        last = float(i)
    ends = starts[1:] + [x.size]
    return [(s, e) for s, e in zip(starts, ends, strict=True) if e - s >= 32]


def _cubic_detrended(seg: np.ndarray) -> np.ndarray:
    """The segment less its least-squares cubic: a drift or wander over a tap's segment goes, the
    mode's tens of periods stay (a high-pass there would ring after the tap's own small mean)."""
    u = np.linspace(-1.0, 1.0, seg.size)
    return seg - np.polyval(np.polyfit(u, seg, 3), u)


def _taper_end(n: int) -> np.ndarray:
    w = np.ones(n)
    m = max(2, int(0.2 * n))
    w[n - m:] = 0.5 * (1 + np.cos(np.pi * np.arange(m) / (m - 1)))
    return w


def _peaks(freqs: np.ndarray, mag: np.ndarray, fmin: float, fmax: float, prominence: float,
           distance: int) -> tuple[list[int], float]:
    """Bins of the peaks standing ``prominence`` x above the band's median; of peaks closer than
    ``distance`` bins (a main lobe's width: the window's side lobes) the highest. With the median."""
    band = (freqs >= fmin) & (freqs <= fmax)
    floor = float(np.median(mag[band])) if np.any(band) else 0.0
    found, _ = sps.find_peaks(mag, prominence=prominence * floor if floor > 0 else None, distance=max(1, distance))
    return [int(i) for i in found if band[i] and mag[i] > prominence * floor], floor


def _band_envelope(x: np.ndarray, fs: float, f: float) -> np.ndarray | None:
    """Envelope of x band-passed to 0.6 ... 1.4 f (zero-phase Butterworth, order 4): the first mode alone,
    hum and the other modes filtered out."""
    nyq = 0.5 * fs
    lo, hi = 0.6 * f, min(1.4 * f, 0.95 * nyq)
    if hi <= lo:
        return None
    sos = sps.butter(4, [lo / nyq, hi / nyq], btype="band", output="sos")
    return np.abs(sps.hilbert(sps.sosfiltfilt(sos, x)))


def _decay_damping(env: np.ndarray, fs: float, f: float, floor: float) -> float:
    """zeta from the log-envelope slope of one tap's decay; nan if under three periods can be fitted."""
    period = fs / f
    k0 = int(np.argmax(env[: max(1, env.size // 2)])) + int(2 * period)  # past the tap and the filter's rise
    if k0 >= env.size:
        return float("nan")
    stop = max(3 * floor, 0.05 * env[k0])  # the decay ends in the noise, or at 5 % (26 dB) of its start
    below = np.flatnonzero(env[k0:] < stop)
    k1 = k0 + (int(below[0]) if below.size else env.size - k0) - int(period)
    if k1 - k0 < int(3 * period):
        return float("nan")
    sigma = -np.polyfit(np.arange(k0, k1) / fs, np.log(env[k0:k1]), 1)[0]
    if not sigma > 0:
        return float("nan")
    return float(sigma / np.hypot(sigma, 2 * np.pi * f))  # e^{-sigma t} sin(omega_d t): zeta = sigma / omega_n


def analyse(x: npt.ArrayLike, fs: float, fmin: float = 1.0, fmax: float | None = None, *, prominence: float = 8.0,
            steady: float = 0.7, onset: float = 0.3) -> Modal:
    """First natural frequency, next peaks, damping and confidence of a signal sampled at fs.

    fmin, fmax: band searched (default 1 Hz ... 0.9 Nyquist); prominence: a peak must stand that
    many times above the spectrum's median in the band.
    """
    x = np.asarray(x, dtype=float).ravel()
    if x.size < 64:
        raise SignalError(f"need at least 64 samples, got {x.size}")
    if not np.all(np.isfinite(x)):
        raise SignalError(f"{int(np.sum(~np.isfinite(x)))} samples are not finite")
    if not (np.isfinite(fs) and fs > 0):
        raise SignalError(f"sampling rate {fs} is not positive")
    if fmax is not None and fmax > 0.5 * fs:
        raise SignalError(f"fmax = {fmax:g} Hz is above the Nyquist frequency {0.5 * fs:g} Hz of a record "
                          f"sampled at {fs:g} Hz")
    fmax = 0.9 * 0.5 * fs if fmax is None else float(fmax)
    if not fmin < fmax:
        raise SignalError(f"empty band {fmin:g} ... {fmax:g} Hz")
    if fmin > 0 and x.size / fs < 1.0 / fmin:
        raise SignalError(f"the record lasts {x.size / fs:.3g} s ({x.size} samples), shorter than one period of "
                          f"fmin = {fmin:g} Hz ({1.0 / fmin:.3g} s): a longer record, or a higher fmin")
    if float(np.ptp(x)) == 0.0:
        raise SignalError("the signal is constant")
    raw = sps.detrend(x, type="linear")
    x = highpass(raw, fs, HIGHPASS_FRACTION * fmin)
    segs = find_taps(x, fs, onset=onset)
    def tap_power(s: int, e: int, nfft: int) -> np.ndarray:
        seg = _cubic_detrended(raw[s:e]) * _taper_end(e - s)
        return np.abs(np.fft.rfft(seg, nfft)) ** 2

    if segs:
        longest = max(e - s for s, e in segs)
        nfft = padded(longest)
        power = np.zeros(nfft // 2 + 1)
        for s, e in segs:
            power += tap_power(s, e, nfft)
        mag = np.sqrt(power / len(segs))
    else:
        nfft = padded(x.size)
        win = sps.get_window("hann", x.size)
        mag = np.abs(np.fft.rfft(x * win, nfft))
    resolution = fs / x.size  # the bin of the whole record's FFT, as the thesis' 10 s at 1 kHz: 0.1 Hz
    freqs = np.fft.rfftfreq(nfft, 1.0 / fs)
    df = freqs[1]
    idx, floor = _peaks(freqs, mag, fmin, fmax, prominence, 3 * nfft // (longest if segs else x.size))
    if not idx:
        raise SignalError(f"no peak stands {prominence:g} x above the spectrum's floor in {fmin:g} ... {fmax:g} Hz")
    # steady lines: a peak whose short-time amplitude (STFT) does not decay. Those of the tap spectra
    # leak (rectangular start) into side lobes; they are listed from the Hann spectrum of the whole record.
    nper = int(min(x.size, max(64, 2 ** np.ceil(np.log2(fs / max(fmin, 0.5))))))
    f_st, _, Z = sps.stft(x, fs, nperseg=nper, noverlap=nper // 2, boundary=None)

    def is_steady(f: float) -> bool:
        row = np.abs(Z[int(np.argmin(np.abs(f_st - f)))])
        return bool(row.size >= 4 and np.percentile(row, 10) > steady * row.max())

    peaks = []
    for k in idx:
        kf, m = interpolate_peak(mag, k)
        if not is_steady(kf * df):
            peaks.append(Peak(float(kf * df), m, False))
    if segs:
        nh = padded(x.size)
        hmag = np.abs(np.fft.rfft(x * sps.get_window("hann", x.size), nh))
        hidx, _ = _peaks(np.fft.rfftfreq(nh, 1.0 / fs), hmag, fmin, fmax, prominence, 3 * nh // x.size)
        hdf = fs / nh
    else:
        hmag, hidx, hdf = mag, idx, df
    for k in hidx:
        kf, m = interpolate_peak(hmag, k)
        if is_steady(kf * hdf):
            peaks.append(Peak(float(kf * hdf), m, True))
    peaks.sort(key=lambda p: p.frequency)
    modes = [p for p in peaks if not p.steady]
    if not modes:
        raise SignalError("only stationary lines (hum?) in the spectrum, no decaying mode: "
                          + ", ".join(f"{p.frequency:.2f} Hz" for p in peaks))
    first = modes[0]
    taps, zetas, tap_f = [], [], []
    benv = _band_envelope(x, fs, first.frequency)
    bfloor = float(np.percentile(benv, 20)) if benv is not None else 0.0
    for s, e in segs:  # each tap's spectrum again (not kept: a long record may hold many taps)
        p = tap_power(s, e, nfft)
        kk = round(first.frequency / df)
        lo, hi = max(1, int(kk * 0.8)), min(p.size - 2, int(kk * 1.2) + 1)
        k = lo + int(np.argmax(p[lo:hi + 1]))
        ft = interpolate_peak(np.sqrt(p), k)[0] * df
        z = _decay_damping(benv[s:e], fs, first.frequency, bfloor) if benv is not None else float("nan")
        taps.append(Tap(s / fs, e / fs, float(ft), z))
        tap_f.append(ft)
        if np.isfinite(z):
            zetas.append(z)
    conf = max(0.0, 1.0 - floor / first.magnitude)
    if len(tap_f) > 1:
        conf /= 1.0 + float(np.std(tap_f)) / resolution
    damping = float(np.mean(zetas)) if zetas else float("nan")
    spread = float(np.std(zetas)) if len(zetas) > 1 else 0.0
    return Modal(first.frequency, float(resolution), float(conf), damping, spread, tuple(peaks), tuple(taps),
                 float(fs), freqs, mag)


def dominant(x: np.ndarray, fs: float, fmin: float = 1.0, fmax: float | None = None) -> tuple[float, float]:
    """(frequency, confidence) of the largest peak of a stationary window (Hann), for a live
    monitor: cheaper than analyse() and never raises on a flat or short window (nan, 0)."""
    x = np.asarray(x, dtype=float).ravel()
    if x.size < 16 or not np.all(np.isfinite(x)) or not fs > 0:
        return float("nan"), 0.0
    x = sps.detrend(x, type="linear")
    nfft = padded(x.size)
    mag = np.abs(np.fft.rfft(x * sps.get_window("hann", x.size), nfft))
    freqs = np.fft.rfftfreq(nfft, 1.0 / fs)
    fmax = 0.5 * fs if fmax is None else fmax
    band = (freqs >= fmin) & (freqs <= fmax)
    if not np.any(band) or float(mag[band].max()) <= 0:
        return float("nan"), 0.0
    k = int(np.flatnonzero(band)[np.argmax(mag[band])])
    kf, m = interpolate_peak(mag, k)
    floor = float(np.median(mag[band]))
    return float(kf * freqs[1]), float(max(0.0, 1.0 - floor / m))
