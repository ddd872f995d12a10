"""Weighting parameter alpha of the adaptive controller (thesis section 4.4.1, Fig 4.7/4.8).

Input: the (estimated) dynamic tire force ``Ftire`` [N]; normalised ``u = Ftire / Fstat`` with
``Fstat = (ms + mu) g``. Two branches, constants from :class:`semiactive.config.AdaptiveConfig`:

* fast (bumps, Eq 4.15): ``e_f = h(u)``, ``alpha_f`` = first-order low-pass of ``e_f`` with time
  constant ``tau_f``. ``h`` (Fig 4.8) is symmetric in ``u``: 0 for ``|u| <= fast_threshold``
  (0.8), rising linearly to 1 at ``|u| = fast_full`` (1.0), 1 above. The low-pass is discretised
  exactly for a sample-and-hold input (``alpha_f += (1 - exp(-dt/tau_f)) (e_f - alpha_f)``), so a
  step in ``e_f`` gives exactly ``1 - exp(-t/tau_f)`` at the samples.
* slow (rough roads, Eq 4.12/4.13): ``e_s = RMS_T(u) - slow_target`` with the RMS over the last
  ``rms_window`` seconds (a true sliding window, Eq 4.12; until the window has filled, the missing
  samples count as zero, so the start-up never overestimates), and
  ``alpha_s = clamp(alpha_s + slow_gain * e_s * dt, 0, 1)`` (integrator with output limits).
  With the defaults (T = 0.5 s, gain 5 /s) an RMS of 1.5x the 1/6 target drives alpha_s from 0 to
  1 in about 2.4 s; when the excitation stops the RMS falls below target and alpha_s integrates
  back to 0 (at most 5/6 per second).
* ``alpha = min(1, alpha_f + alpha_s)``.

The default ``tau_f = 50 ms`` is long enough to stop alpha chattering at the tire's own
oscillation (~11 Hz wheel hop, period 90 ms) and short enough to act within the first half
period of a bump (the thesis bump at 10 m/s lasts 150 ms).
"""

from __future__ import annotations

import math

from semiactive.config import AdaptiveConfig


def fast_error(u: float, threshold: float, full: float) -> float:
    """Heuristic h(u) of Fig 4.8: 0 below ``threshold``, linear to 1 at ``full``, symmetric."""
    a = abs(u)
    if a <= threshold:
        return 0.0
    if a >= full:
        return 1.0
    return (a - threshold) / (full - threshold)


class AlphaAdaptation:
    """Fig 4.7: ``update(Ftire) -> (alpha_f, alpha_s, alpha)``, one call per control cycle."""

    __slots__ = (
        "_buf",
        "_decay",
        "_full",
        "_gain_dt",
        "_idx",
        "_inv_fstat",
        "_n",
        "_sum",
        "_target",
        "_threshold",
        "alpha",
        "alpha_f",
        "alpha_s",
        "cfg",
        "dt",
        "static_tire_force",
    )

    def __init__(self, cfg: AdaptiveConfig, static_tire_force: float, dt: float) -> None:
        if not static_tire_force > 0.0:
            raise ValueError(f"static_tire_force must be > 0 (got {static_tire_force})")
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 (got {dt})")
        self.cfg = cfg
        self.dt = float(dt)
        self.static_tire_force = float(static_tire_force)
        self._inv_fstat = 1.0 / self.static_tire_force
        self._threshold = float(cfg.fast_threshold)
        self._full = float(cfg.fast_full)
        self._decay = 1.0 - math.exp(-self.dt / cfg.tau_f)
        self._target = float(cfg.slow_target)
        self._gain_dt = float(cfg.slow_gain) * self.dt
        self._n = max(1, round(cfg.rms_window / self.dt))
        self._buf = [0.0] * self._n
        self.reset()

    @property
    def window_samples(self) -> int:
        """Number of samples in the RMS window T (``rms_window / dt``)."""
        return self._n

    def reset(self) -> None:
        """Back to the smooth-road state: alphas 0 and an empty RMS window."""
        buf = self._buf
        for k in range(self._n):
            buf[k] = 0.0
        self._idx = 0
        self._sum = 0.0
        self.alpha_f = 0.0
        self.alpha_s = 0.0
        self.alpha = 0.0

    def rms_ratio(self) -> float:
        """Current ``RMS_T(Ftire / Fstat)`` (Eq 4.12 normalised)."""
        return math.sqrt(max(self._sum, 0.0) / self._n)

    def update(self, tire_force: float) -> tuple[float, float, float]:
        """Dynamic tire force [N] in, ``(alpha_f, alpha_s, alpha)`` out (Fig 4.7)."""
        u = tire_force * self._inv_fstat
        if u != u:  # NaN: hold the previous alphas rather than poisoning the running sums
            return self.alpha_f, self.alpha_s, self.alpha

        # fast branch: h(u) then first-order low-pass
        e_f = fast_error(u, self._threshold, self._full)
        alpha_f = self.alpha_f + self._decay * (e_f - self.alpha_f)

        # slow branch: sliding-window RMS, integrator limited to [0, 1]
        u2 = u * u
        i = self._idx
        buf = self._buf
        s = self._sum + u2 - buf[i]
        buf[i] = u2
        i += 1
        if i == self._n:
            i = 0
            # re-sum once per window so rounding in the running sum cannot accumulate
            s = math.fsum(buf)
        self._idx = i
        self._sum = s
        rms = math.sqrt(s / self._n) if s > 0.0 else 0.0
        alpha_s = self.alpha_s + self._gain_dt * (rms - self._target)
        if alpha_s < 0.0:
            alpha_s = 0.0
        elif alpha_s > 1.0:
            alpha_s = 1.0

        alpha = alpha_f + alpha_s
        if alpha > 1.0:
            alpha = 1.0
        self.alpha_f = alpha_f
        self.alpha_s = alpha_s
        self.alpha = alpha
        return alpha_f, alpha_s, alpha
