"""Discrete filters of the Fig 4.5 estimator, designed once and run on python floats.

The thesis (section 4.3) puts a first-order low-pass (~30 Hz) in front of the differentiators and
a first-order high-pass (~0.5 Hz) in front of the integrator. Here both are second-order
Butterworth sections with the same corner frequencies, for two reasons:

* amplitude: a first-order 30 Hz low-pass is already 5 % low at 10 Hz and a first-order 0.5 Hz
  high-pass 3 % low at 2 Hz; the Butterworth sections stay within 0.6 % and 0.2 % there;
* the second derivative of travel (needed for the unsprung acceleration, Eq 4.4) then has a
  bounded high-frequency gain (``wc**2``) instead of one growing with frequency.

The differentiation and the integration are folded into the filter transfer functions
(``s*LP(s)``, ``s**2*LP(s)``, ``HP(s)/s``), so nothing drifts and no separate finite difference
adds phase. Each analog section is discretised with the bilinear (Tustin) transform,
pre-warped so the corner frequency is exact. :func:`frequency_response` gives the resulting
gain and phase (docs/control.md tabulates them at 1, 5 and 10 Hz).

The hot paths (the estimator, 4x per control cycle) run the updates on local floats: coefficients
and states are read as tuples once per step, so one update is a handful of float operations.
"""

from __future__ import annotations

import cmath
import math

SQRT2 = math.sqrt(2.0)

Biquad = tuple[float, float, float, float, float]
"""Normalised digital biquad (b0, b1, b2, a1, a2):
``H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)``."""


def prewarped(cutoff_hz: float, dt: float) -> float:
    """Analog corner [rad/s] that the Tustin transform maps onto ``cutoff_hz`` exactly."""
    if not 0.0 < cutoff_hz < 0.5 / dt:
        raise ValueError(f"cutoff {cutoff_hz} Hz must be between 0 and Nyquist ({0.5 / dt:g} Hz)")
    return 2.0 / dt * math.tan(math.pi * cutoff_hz * dt)


def tustin(num: tuple[float, float, float], den: tuple[float, float, float], dt: float) -> Biquad:
    """Bilinear transform of ``(n2 s^2 + n1 s + n0) / (d2 s^2 + d1 s + d0)``."""
    k = 2.0 / dt
    n2, n1, n0 = num
    d2, d1, d0 = den

    def poly(c2: float, c1: float, c0: float) -> tuple[float, float, float]:
        # (1+z^-1)^2 * (c2 s^2 + c1 s + c0) with s = k (1 - z^-1)/(1 + z^-1)
        return (
            c2 * k * k + c1 * k + c0,
            -2.0 * c2 * k * k + 2.0 * c0,
            c2 * k * k - c1 * k + c0,
        )

    b0, b1, b2 = poly(n2, n1, n0)
    a0, a1, a2 = poly(d2, d1, d0)
    return (b0 / a0, b1 / a0, b2 / a0, a1 / a0, a2 / a0)


def butterworth_lowpass_den(wc: float) -> tuple[float, float, float]:
    """Denominator ``s^2 + sqrt2 wc s + wc^2`` of the 2nd-order Butterworth section."""
    return (1.0, SQRT2 * wc, wc * wc)


def lowpass_derivative_biquads(cutoff_hz: float, dt: float) -> tuple[Biquad, Biquad, Biquad]:
    """``LP(s)``, ``s LP(s)`` and ``s^2 LP(s)`` (same poles) for the travel branch of Fig 4.5."""
    wc = prewarped(cutoff_hz, dt)
    den = butterworth_lowpass_den(wc)
    g = wc * wc
    return (
        tustin((0.0, 0.0, g), den, dt),
        tustin((0.0, g, 0.0), den, dt),
        tustin((g, 0.0, 0.0), den, dt),
    )


def highpass_integrator_biquad(cutoff_hz: float, dt: float) -> Biquad:
    """``HP(s)/s = s / (s^2 + sqrt2 wc s + wc^2)``: the high-pass-then-integrate of Fig 4.5."""
    wc = prewarped(cutoff_hz, dt)
    return tustin((0.0, 1.0, 0.0), butterworth_lowpass_den(wc), dt)


def frequency_response(bq: Biquad, freq_hz: float, dt: float) -> complex:
    """Complex gain of a digital biquad at ``freq_hz``."""
    b0, b1, b2, a1, a2 = bq
    z1 = cmath.exp(-2j * math.pi * freq_hz * dt)
    return (b0 + b1 * z1 + b2 * z1 * z1) / (1.0 + a1 * z1 + a2 * z1 * z1)


class Biquad1:
    """One biquad in transposed direct form II (good numerics for low corners)."""

    __slots__ = ("a1", "a2", "b0", "b1", "b2", "primed", "s1", "s2")

    def __init__(self, bq: Biquad) -> None:
        self.b0, self.b1, self.b2, self.a1, self.a2 = bq
        self.reset()

    def reset(self) -> None:
        self.s1 = 0.0
        self.s2 = 0.0
        self.primed = False

    def rest_state(self, x: float) -> tuple[float, float]:
        """``(s1, s2)`` as if ``x`` had been the input forever (no start-up transient)."""
        b0, b1, b2, a1, a2 = self.b0, self.b1, self.b2, self.a1, self.a2
        y = (b0 + b1 + b2) / (1.0 + a1 + a2) * x
        s2 = b2 * x - a2 * y
        return b1 * x - a1 * y + s2, s2

    def prime(self, x: float) -> None:
        """Set the states as if ``x`` had been the input forever (no start-up transient)."""
        self.s1, self.s2 = self.rest_state(x)
        self.primed = True

    def update(self, x: float) -> float:
        if not self.primed:
            self.prime(x)
        y = self.b0 * x + self.s1
        self.s1 = self.b1 * x - self.a1 * y + self.s2
        self.s2 = self.b2 * x - self.a2 * y
        return y


class LowpassDerivatives:
    """Design of ``LP(s)``, ``s LP(s)`` and ``s^2 LP(s)`` of one input, run in direct form II
    with shared states ``w1, w2`` (the last two ``w``).

    By construction (:func:`tustin` of the three numerators) the digital numerators are
    ``g0 (1 + 2 z^-1 + z^-2)``, ``g1 (1 - z^-2)`` and ``g2 (1 - 2 z^-1 + z^-2)``, so one update
    is ``w = x - a1 w1 - a2 w2`` and the outputs ``g0 (w + 2 w1 + w2)``, ``g1 (w - w2)``,
    ``g2 (w - 2 w1 + w2)``. The estimator runs that update itself on states it keeps (several
    filters with the same poles in one step, the states as one tuple): this class holds the
    coefficients and the rest state.
    """

    __slots__ = ("a1", "a2", "g0", "g1", "g2")

    def __init__(self, cutoff_hz: float, dt: float) -> None:
        lp, d1, d2 = lowpass_derivative_biquads(cutoff_hz, dt)
        self.a1, self.a2 = lp[3], lp[4]
        self.g0 = lp[0]
        self.g1 = d1[0]
        self.g2 = d2[0]

    def rest_state(self, x: float) -> float:
        """``w1 = w2`` as if ``x`` had been the input forever (zero derivatives)."""
        return x / (1.0 + self.a1 + self.a2)
