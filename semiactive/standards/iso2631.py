"""ISO 2631-1:1997 frequency weighting Wk (vertical whole-body vibration, seated).

One implementation for the whole project: the frequency-domain cost of the thesis (Q2631(f) in
Eq 3.10-3.13, Fig 3.1) and the simulator's time-domain comfort metric both use it.

The weighting is the product of four analog sections (ISO 2631-1 Annex A, with ``s = j*2*pi*f``):

* band limiting high-pass ``Hh = s^2 / (s^2 + w1/Q1 s + w1^2)`` (f1 = 0.4 Hz, Q1 = 1/sqrt 2),
* band limiting low-pass ``Hl = w2^2 / (s^2 + w2/Q2 s + w2^2)`` (f2 = 100 Hz, Q2 = 1/sqrt 2),
* acceleration-velocity transition ``Ht = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)``
  (f3 = f4 = 12.5 Hz, Q4 = 0.63),
* upward step ``Hs = (w5/w6)^2 (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2)``
  (f5 = 2.37 Hz, f6 = 3.35 Hz, Q5 = Q6 = 0.91).

The thesis gives no parameter values (it cites the standard); note that f6 = 3.35 Hz, not f5:
with f5 = f6 the upward step would be identically one.

The digital filter (:func:`wk_sos`) is each section through the prewarped bilinear transform, as
one second-order-section cascade. At fs = 1000 Hz it follows the analog gain within 1 % from
0.5 Hz to 80 Hz (tested); the residual error is frequency warping, so it grows as fs falls
(measured worst case: 0.1 % at 1000 Hz, 0.5 % at 500 Hz; 7 % at 250 Hz, where the design
band ends at fs/4 = 62.5 Hz).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Final

import numpy as np
import numpy.typing as npt
from scipy import optimize, signal

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]


@dataclass(frozen=True)
class WeightingParameters:
    """Corner frequencies [Hz] and quality factors of one ISO 2631-1 weighting (Table A.2)."""

    f1_hz: float
    f2_hz: float
    f3_hz: float
    f4_hz: float
    q4: float
    f5_hz: float
    f6_hz: float
    q5: float
    q6: float
    q1: float = 1.0 / math.sqrt(2.0)
    q2: float = 1.0 / math.sqrt(2.0)


WK: Final = WeightingParameters(
    f1_hz=0.4,
    f2_hz=100.0,
    f3_hz=12.5,
    f4_hz=12.5,
    q4=0.63,
    f5_hz=2.37,
    f6_hz=3.35,
    q5=0.91,
    q6=0.91,
)


@dataclass(frozen=True)
class TabulatedWeight:
    """One row of ISO 2631-1 Table 3: one-third-octave band and its Wk weight (factor, not dB)."""

    band: int  # band number x of the standard
    nominal_hz: float  # the standard computes the weights at the nominal centre frequency
    weight: float


def _rows(
    first_band: int, nominal: Sequence[float], factor_x1000: Sequence[float]
) -> tuple[TabulatedWeight, ...]:
    return tuple(
        TabulatedWeight(first_band + i, f, w / 1000.0)
        for i, (f, w) in enumerate(zip(nominal, factor_x1000, strict=True))
    )


# ISO 2631-1:1997 Table 3, column Wk (the standard lists factor x 1000), bands -10 .. 26.
WK_TABLE: Final[tuple[TabulatedWeight, ...]] = _rows(
    -10,
    (0.1, 0.125, 0.16, 0.2, 0.25, 0.315, 0.4, 0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0,
     5.0, 6.3, 8.0, 10.0, 12.5, 16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0, 80.0, 100.0, 125.0,
     160.0, 200.0, 250.0, 315.0, 400.0),
    (31.2, 48.6, 79.0, 121.0, 182.0, 263.0, 352.0, 418.0, 459.0, 477.0, 482.0, 484.0, 494.0,
     531.0, 631.0, 804.0, 967.0, 1039.0, 1054.0, 1036.0, 988.0, 902.0, 768.0, 636.0, 513.0,
     405.0, 314.0, 246.0, 186.0, 132.0, 88.7, 54.0, 28.5, 15.2, 7.9, 3.98, 1.95),
)  # fmt: skip


@dataclass(frozen=True)
class _Section:
    """Analog biquad ``(b[0] s^2 + b[1] s + b[2]) / (a[0] s^2 + a[1] s + a[2])``."""

    b: tuple[float, float, float]
    a: tuple[float, float, float]
    prewarp_hz: float


def _sections(p: WeightingParameters, band_limit: bool = True) -> list[_Section]:
    w1, w2, w3, w4, w5, w6 = (
        2.0 * math.pi * f for f in (p.f1_hz, p.f2_hz, p.f3_hz, p.f4_hz, p.f5_hz, p.f6_hz)
    )
    sections = [
        _Section((1.0, 0.0, 0.0), (1.0, w1 / p.q1, w1 * w1), p.f1_hz),
        # Ht with numerator and denominator multiplied by w4^2.
        _Section((0.0, w4 * w4 / w3, w4 * w4), (1.0, w4 / p.q4, w4 * w4), p.f4_hz),
        # Hs = (w5/w6)^2 * (w5^2 + ...)/w5^2 / ((w6^2 + ...)/w6^2) = (s^2 + w5/Q5 s + w5^2)/(...).
        _Section(
            (1.0, w5 / p.q5, w5 * w5), (1.0, w6 / p.q6, w6 * w6), math.sqrt(p.f5_hz * p.f6_hz)
        ),
    ]
    if band_limit:
        sections.append(_Section((0.0, 0.0, w2 * w2), (1.0, w2 / p.q2, w2 * w2), p.f2_hz))
    return sections


def _analog(sections: Sequence[_Section], f_hz: FloatArray) -> ComplexArray:
    s = 2j * np.pi * f_hz
    h = np.ones_like(s)
    for sec in sections:
        h = h * (np.polyval(sec.b, s) / np.polyval(sec.a, s))
    return np.asarray(h, dtype=np.complex128)


def wk_response(
    f_hz: npt.ArrayLike, params: WeightingParameters = WK, *, band_limit: bool = True
) -> ComplexArray:
    """Complex analog Wk weighting Q2631(j 2 pi f) at frequencies ``f_hz`` [Hz] (Eq 3.10).

    ``band_limit=False`` leaves out the 100 Hz low-pass (the same switch as :func:`wk_sos`).
    """
    return _analog(_sections(params, band_limit), np.asarray(f_hz, dtype=np.float64))


def wk_analog_sections(
    params: WeightingParameters = WK, *, band_limit: bool = True
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """The analog weighting as a cascade of biquads ``(b, a)``, each ``(b0 s^2 + b1 s + b2) /
    (a0 s^2 + a1 s + a2)`` (the rational form of Annex A, for state-space models such as the
    Lyapunov ride bound); their product is :func:`wk_response`."""
    return [(sec.b, sec.a) for sec in _sections(params, band_limit)]


def wk_gain(
    f_hz: npt.ArrayLike, params: WeightingParameters = WK, *, band_limit: bool = True
) -> FloatArray:
    """Magnitude ``|Q2631(f)|`` of the analog Wk weighting (a factor; Fig 3.1 shows it in dB)."""
    return np.asarray(np.abs(wk_response(f_hz, params, band_limit=band_limit)), dtype=np.float64)


#: Band over which the digital filter is designed to follow the analog weighting: the frequency
#: range ISO 2631-1 assesses for health and comfort.
DESIGN_BAND_HZ: Final = (0.5, 80.0)


def _digital_sos(
    sections: Sequence[_Section], prewarp_hz: Sequence[float], fs: float
) -> FloatArray:
    rows = []
    for sec, fp in zip(sections, prewarp_hz, strict=True):
        w0 = 2.0 * math.pi * fp
        # s = k (1 - 1/z)/(1 + 1/z) with k chosen so that w0 maps exactly onto itself.
        k = w0 / math.tan(w0 / (2.0 * fs))
        bz, az = _bilinear_biquad(sec.b, k), _bilinear_biquad(sec.a, k)
        rows.append(np.concatenate([bz / az[0], az / az[0]]))
    return np.asarray(rows, dtype=np.float64)


def _sos_response(sos: FloatArray, zinv: ComplexArray) -> ComplexArray:
    """Frequency response of ``sos`` at the points ``1/z = zinv`` (cheaper than sosfreqz)."""
    h = np.ones_like(zinv)
    for b0, b1, b2, a0, a1, a2 in sos:
        h = h * ((b0 + zinv * (b1 + zinv * b2)) / (a0 + zinv * (a1 + zinv * a2)))
    return np.asarray(h, dtype=np.complex128)


def _bilinear_biquad(c: tuple[float, float, float], k: float) -> FloatArray:
    """``c0 s^2 + c1 s + c2`` with ``s = k (1 - 1/z)/(1 + 1/z)``, times ``(1 + 1/z)^2``."""
    c0, c1, c2 = c[0] * k * k, c[1] * k, c[2]
    return np.array([c0 + c1 + c2, 2.0 * (c2 - c0), c0 - c1 + c2])


@lru_cache(maxsize=32)
def _design(fs: float, params: WeightingParameters, band_limit: bool) -> FloatArray:
    sections = _sections(params, band_limit)
    corners = [sec.prewarp_hz for sec in sections]
    lo, hi = DESIGN_BAND_HZ[0], min(DESIGN_BAND_HZ[1], 0.25 * fs)
    f = np.geomspace(lo, hi, 160)
    target = np.abs(_analog(sections, f))
    zinv = np.exp(-2j * np.pi * f / fs)
    # Bilinear warping only matters for the sections whose gain still slopes near the top of the
    # band (the 1/f transition and the band-limiting low-pass); their prewarp frequencies are
    # chosen to minimise the worst relative gain error over the design band.
    tuned = [i for i, sec in enumerate(sections) if sec.prewarp_hz >= params.f4_hz]
    ceiling = 0.45 * fs

    def prewarps(log_fp: FloatArray) -> list[float]:
        fp = list(corners)
        for i, v in zip(tuned, log_fp, strict=True):
            fp[i] = min(math.exp(float(v)), ceiling)
        return fp

    def worst_error(log_fp: FloatArray) -> float:
        h = _sos_response(_digital_sos(sections, prewarps(log_fp), fs), zinv)
        return float(np.max(np.abs(np.abs(h) / target - 1.0)))

    x0 = np.log([min(corners[i], 0.9 * ceiling) for i in tuned])
    best = optimize.minimize(
        worst_error, x0, method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-6}
    )
    x = best.x if best.fun < worst_error(x0) else x0
    sos = _digital_sos(sections, prewarps(x), fs)
    sos.setflags(write=False)
    return sos


def wk_sos(fs: float, params: WeightingParameters = WK, *, band_limit: bool = True) -> FloatArray:
    """Digital Wk filter for sample rate ``fs`` [Hz] as second-order sections (scipy ``sos``).

    Each analog section goes through the bilinear transform with prewarping: the high-pass and
    the upward step at their own corner frequencies, the acceleration-velocity transition and
    the 100 Hz low-pass at frequencies chosen (once per ``fs``, cached) to minimise the worst
    relative gain error over :data:`DESIGN_BAND_HZ` (capped at fs/4). The 100 Hz band-limiting
    low-pass needs ``fs > 2*f2``; for slower signals pass ``band_limit=False`` (that section then
    only acts above Nyquist anyway).
    """
    if not math.isfinite(fs) or fs <= 0.0:
        raise ValueError(f"sample rate must be a positive number of Hz, got {fs!r}")
    highest = params.f2_hz if band_limit else max(params.f4_hz, params.f6_hz)
    if fs <= 2.0 * highest:
        hint = " (or pass band_limit=False)" if band_limit else ""
        raise ValueError(
            f"Wk filter needs a sample rate above {2.0 * highest:g} Hz{hint}, got {fs:g} Hz"
        )
    return np.array(_design(float(fs), params, band_limit))


def wk_filter(accel: npt.ArrayLike, fs: float, *, band_limit: bool = True) -> FloatArray:
    """Wk-weighted acceleration [m/s^2] of the samples ``accel`` [m/s^2] taken at ``fs`` [Hz].

    Causal filtering (like a measuring instrument), along the last axis, from rest.
    """
    x = np.asarray(accel, dtype=np.float64)
    return np.asarray(signal.sosfilt(wk_sos(fs, band_limit=band_limit), x), dtype=np.float64)


def wk_weighted_rms(
    accel: npt.ArrayLike, fs: float, *, settle_s: float = 0.0, band_limit: bool = True
) -> float:
    """RMS of the Wk-weighted acceleration [m/s^2] (the time-domain a_comf of Eq 3.14).

    ``settle_s`` [s] of the filtered signal are dropped before the RMS so the filter's start-up
    transient (the 0.4 Hz high-pass settles in a few seconds) does not count.
    """
    y = wk_filter(accel, fs, band_limit=band_limit)
    skip = round(settle_s * fs)
    if y.ndim != 1:
        raise ValueError("wk_weighted_rms expects a one-dimensional signal")
    if skip >= y.size:
        raise ValueError(f"signal of {y.size / fs:g} s is not longer than settle_s={settle_s:g} s")
    return float(np.sqrt(np.mean(y[skip:] ** 2)))
