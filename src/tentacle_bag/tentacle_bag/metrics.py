"""Signal metrics on arrays (ROS-free, no bag): step response and a decaying mode.

Units follow the inputs: times in s, angles in rad, tension in N.

* :func:`step_response` - rise time (10-90 %), overshoot, peak time, 2 % settling time of a
  step response, against its own final value (MATLAB ``stepinfo`` conventions).
* :func:`dominant_mode` - frequency, exponential decay rate and damping ratio of the strongest
  oscillation in a signal (the ringing of the cable tension after a step): the spectral peak
  gives the frequency, the Hilbert envelope of the band-passed signal a log-linear decay fit,
  and a least-squares fit of ``A exp(-sigma t) cos(2 pi f t + phi) + c`` refines both.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tentacle_bag.errors import BagError


@dataclass(frozen=True)
class StepResponse:
    """Metrics of one step response; times from the step instant [s]."""

    initial: float  #: value before the step
    final: float  #: steady value (mean of the last ``final_window`` of the record)
    amplitude: float  #: final - initial
    rise_time: float | None  #: 10 % -> 90 % of the amplitude [s] (None: never reached)
    overshoot: float  #: peak beyond the final value, percent of |amplitude| (>= 0)
    peak_time: float | None  #: time of the largest excursion [s]
    settling_time: float | None  #: from the step until it stays within the band [s]
    settled: bool  #: False if it is still outside the band at the end of the record
    band: float  #: settling band, fraction of |amplitude| (0.02)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _as_arrays(t: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    ta = np.asarray(t, dtype=np.float64).ravel()
    ya = np.asarray(y, dtype=np.float64).ravel()
    if ta.shape != ya.shape:
        raise BagError(f"time and signal differ in length ({ta.size} vs {ya.size})")
    keep = np.isfinite(ta) & np.isfinite(ya)
    return ta[keep], ya[keep]


def _first_crossing(t: NDArray[np.float64], s: NDArray[np.float64], level: float) -> float | None:
    """First time ``s`` (rising in the positive sense) reaches ``level``, interpolated."""
    idx = np.flatnonzero(s >= level)
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    s0, s1 = s[i - 1], s[i]
    frac = (level - s0) / (s1 - s0) if s1 != s0 else 0.0
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def step_response(
    t: ArrayLike,
    y: ArrayLike,
    *,
    t_step: float = 0.0,
    initial: float | None = None,
    final: float | None = None,
    band: float = 0.02,
    final_window: float = 0.25,
    rise: tuple[float, float] = (0.1, 0.9),
) -> StepResponse:
    """Metrics of the response ``y(t)`` to a step at ``t_step``.

    ``initial``: the value before the step (default: mean of ``y`` over the 50 ms before
    ``t_step``, else ``y`` at the step). ``final``: the steady value (default: mean of the last
    ``final_window`` fraction of the samples after the step). Settling: the response stays
    within ``band * |final - initial|`` of ``final`` from the settling time on.
    """
    ta, ya = _as_arrays(t, y)
    after = ta >= t_step
    if np.count_nonzero(after) < 3:
        raise BagError(f"step at t={t_step:g} s: fewer than 3 samples after it")
    if initial is None:
        before = (ta < t_step) & (ta >= t_step - 0.05)
        initial = float(ya[before].mean()) if before.any() else float(ya[after][0])
    tt = ta[after] - t_step
    yy = ya[after]
    if final is None:
        n = max(1, int(round(final_window * yy.size)))
        final = float(yy[-n:].mean())
    amp = final - initial
    if amp == 0.0 or not math.isfinite(amp):
        raise BagError(f"step at t={t_step:g} s: zero amplitude (initial = final = {final:g})")
    sgn = 1.0 if amp > 0 else -1.0
    s = sgn * (yy - initial)  # rising, in units of the signal
    a = abs(amp)
    t_lo = _first_crossing(tt, s, rise[0] * a)
    t_hi = _first_crossing(tt, s, rise[1] * a)
    rise_time = None if t_lo is None or t_hi is None else t_hi - t_lo
    k_peak = int(np.argmax(s))
    overshoot = max(0.0, (float(s[k_peak]) - a) / a * 100.0)
    outside = np.flatnonzero(np.abs(yy - final) > band * a)
    if outside.size == 0:
        settling, settled = 0.0, True
    elif outside[-1] == yy.size - 1:
        settling, settled = None, False
    else:
        i = int(outside[-1])
        e0 = abs(yy[i] - final) - band * a
        e1 = abs(yy[i + 1] - final) - band * a
        frac = e0 / (e0 - e1) if e0 != e1 else 1.0
        settling, settled = float(tt[i] + frac * (tt[i + 1] - tt[i])), True
    return StepResponse(initial, final, amp, rise_time, overshoot, float(tt[k_peak]),
                        settling, settled, band)


@dataclass(frozen=True)
class ModeFit:
    """The dominant oscillation of a signal: ``A exp(-decay_rate t) cos(2 pi f t + phase)``."""

    frequency: float  #: damped frequency f [Hz]
    decay_rate: float  #: sigma [1/s] (envelope ~ exp(-sigma t))
    damping_ratio: float  #: sigma / sqrt(sigma^2 + (2 pi f)^2)
    amplitude: float  #: envelope at the start of the fit window
    t_start: float  #: start of the fit window [s]
    t_end: float  #: end of the fit window [s]
    method: str  #: "least_squares" or "envelope"
    r2: float  #: coefficient of determination of the fit (1 = perfect)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def rms(x: ArrayLike) -> float:
    """Root mean square of ``x - mean(x)`` (the ripple about its mean)."""
    a = np.asarray(x, dtype=np.float64)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return math.nan
    return float(np.sqrt(np.mean((a - a.mean()) ** 2)))


def dominant_mode(
    t: ArrayLike,
    x: ArrayLike,
    *,
    f_min: float = 0.3,
    f_max: float | None = None,
) -> ModeFit | None:
    """Frequency and decay rate of the strongest oscillation in ``x(t)`` (see module doc).

    Needs roughly uniform sampling and at least three periods of the mode in the record;
    returns None when there is no usable oscillation (too short, flat, or the envelope does not
    rise above the noise).
    """
    ta, xa = _as_arrays(t, x)
    if ta.size < 32:
        return None
    dt = float(np.median(np.diff(ta)))
    if not dt > 0:
        return None
    fs = 1.0 / dt
    # resample onto a uniform grid (dropped samples would smear the spectrum)
    tu = np.arange(ta[0], ta[-1], dt)
    xu = np.interp(tu, ta, xa)
    xu = xu - xu[-max(1, xu.size // 5):].mean()
    if not np.any(xu):
        return None
    n = xu.size
    nfft = 1 << int(math.ceil(math.log2(8 * n)))
    spec = np.abs(np.fft.rfft((xu - xu.mean()) * np.hanning(n), nfft))
    freqs = np.fft.rfftfreq(nfft, dt)
    hi = min(f_max if f_max is not None else 0.45 * fs, 0.45 * fs)
    lo = max(f_min, 3.0 / (tu[-1] - tu[0]))  # three periods in the record at least
    sel = (freqs >= lo) & (freqs <= hi)
    if not sel.any():
        return None
    k = int(np.flatnonzero(sel)[np.argmax(spec[sel])])
    if 0 < k < spec.size - 1:  # parabolic interpolation of the peak
        a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
        p = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
        f0 = float(freqs[k] + p * (freqs[1] - freqs[0]))
    else:
        f0 = float(freqs[k])
    if not f0 > 0:
        return None

    from scipy.optimize import curve_fit
    from scipy.signal import butter, hilbert, sosfiltfilt

    lo_b, hi_b = f0 / 1.6, min(f0 * 1.6, 0.45 * fs)
    sos = butter(2, [lo_b, hi_b], btype="bandpass", fs=fs, output="sos")
    xf = sosfiltfilt(sos, xu)
    env = np.abs(hilbert(xf))
    edge = int(round(1.5 * fs / f0))
    if n - 2 * edge < int(2 * fs / f0):
        return None
    tw, ew, xw = tu[edge:n - edge], env[edge:n - edge], xf[edge:n - edge]
    # where the envelope stands clear of the residual (noise) floor
    resid = xu[edge:n - edge] - xw
    floor = 3.0 * float(np.sqrt(np.mean(resid ** 2))) / math.sqrt(max(1.0, fs / (hi_b - lo_b)))
    strong = ew > max(floor, 0.02 * float(ew.max()))
    if np.count_nonzero(strong) < int(2 * fs / f0):
        return None
    last = int(np.flatnonzero(strong)[-1])
    first = int(np.argmax(ew[:last + 1]))  # from the envelope's peak on
    if last - first < int(2 * fs / f0):
        first = 0
    tfit, efit, xfit = tw[first:last + 1], ew[first:last + 1], xw[first:last + 1]
    # the least-squares fit runs on the unfiltered signal (a band-pass filter's own ringing
    # would bias the decay rate); the other modes and the noise average out
    xraw = xu[edge:n - edge][first:last + 1]
    slope, icpt = np.polyfit(tfit - tfit[0], np.log(efit), 1)
    sigma_env = -float(slope)
    a_env = float(math.exp(icpt))

    def model(tt: NDArray[np.float64], amp: float, sig: float, f: float, ph: float,
              c: float) -> NDArray[np.float64]:
        return np.asarray(amp * np.exp(-sig * tt) * np.cos(2 * np.pi * f * tt + ph) + c)

    tau = tfit - tfit[0]
    # phase from the analytic signal at the window start
    ph0 = float(np.angle(hilbert(xf)[edge + first]))
    method, freq, sigma, amp = "envelope", f0, sigma_env, a_env
    try:
        popt, _ = curve_fit(model, tau, xraw, p0=[a_env, sigma_env, f0, ph0, 0.0],
                            maxfev=4000)
        a_fit, s_fit, f_fit = float(abs(popt[0])), float(popt[1]), float(abs(popt[2]))
        if abs(f_fit - f0) < 0.25 * f0 and math.isfinite(s_fit):
            method, freq, sigma, amp = "least_squares", f_fit, s_fit, a_fit
    except (RuntimeError, ValueError):
        pass
    if method == "envelope":
        pred, ref = model(tau, amp, sigma, freq, ph0, 0.0), xfit
    else:
        pred, ref = model(tau, *popt), xraw
    ss_res = float(np.sum((ref - pred) ** 2))
    ss_tot = float(np.sum((ref - ref.mean()) ** 2)) or 1.0
    omega = 2 * math.pi * freq
    zeta = sigma / math.sqrt(sigma ** 2 + omega ** 2)
    return ModeFit(freq, sigma, zeta, amp, float(tfit[0]), float(tfit[-1]), method,
                   1.0 - ss_res / ss_tot)
