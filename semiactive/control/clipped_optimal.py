"""The default law ``clipped_optimal``: LQR with the coil lag in the model, clipped to the damper.

Design model (thesis Eq 4.1/4.2, tire in contact, from the static equilibrium), the quarter car
of one corner with the damper force as a state that follows the demand ``u`` through the coil's
first-order lag (``amplifier.coil_time_constant`` tau; issue 20: the yield force lags, its
direction follows the rattle velocity at once)::

    x = [q, zs', d, zu', Fd]     q = zs - zu, d = zu - zr
    q'   = zs' - zu'
    zs'' = (-kp q + Fd) / ms
    d'   = zu' - zr'
    zu'' = ( kp q - Fd - kt d) / mu
    Fd'  = (u - Fd) / tau

sampled every ``dt`` with a zero-order hold on ``u`` (exact: ``scipy.linalg.expm``), cost
``sum (accel_w zs''^2 + tire_w (kt d)^2 + travel_w q^2 + r u^2) dt`` with
``r = force_weight accel_w / ms^2``. The discrete Riccati equation gives ``u = -K x``; the
semi-active damper realises the passive part of it (``Fd v <= 0``, else 0: clipped-optimal
control) as far as the map reaches at the present rattle velocity (the inverse map saturates at
0 A and ``i_max``). ``model_coil_lag: false`` designs on the lag-free quarter car instead
(``x = [q, zs', d, zu']``).

Road-adaptive gain: one gain per tire-force weight, precomputed; the gain actually used is
blended linearly between them by the estimated road roughness ``rho = sqrt(mean min(1, (Ftire /
Fstat)^2))`` (running mean with time constant ``roughness_window``), each gain applying fully at
its ``roughness`` entry: the thesis's alpha idea (more road holding when the tire force grows
towards the static load, section 4.4.1) done with an optimal design instead of two laws.

Preview (full car, rear corners; :class:`RoadPreview`): with the road velocity ``w = zr'`` known
ahead, the optimal control of ``x+ = A x + B u + G w`` is (LQ tracking with a known disturbance)
``u_k = -K x_k - L sum_j (A - B K)'^j P G w_{k+j}``, ``L = (R + B' P B)^-1 B'``. The taps are
summed over blocks of ``preview_step`` so that the feed-forward is a short weighted sum of road
heights ahead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from semiactive.config import ClippedOptimalConfig, CornerConfig
from semiactive.control.controllers import ForceController
from semiactive.control.estimator import CornerState


@dataclass(frozen=True)
class LagLQRDesign:
    """One discrete design: state gain ``gain`` (``u = -gain . x``) and preview taps
    ``preview_taps[m]`` [N/m] on the road rise over block ``m`` ahead (``u_ff = -sum_m
    taps[m] (zr(block m+1 start) - zr(block m start))``)."""

    gain: tuple[float, ...]
    preview_taps: tuple[float, ...]
    preview_step: float


def lag_lqr_design(
    corner: CornerConfig,
    accel_w: float,
    tire_w: float,
    travel_w: float,
    force_weight: float,
    coil_time_constant: float,
    dt: float,
    *,
    model_coil_lag: bool = True,
    preview_horizon: float = 0.0,
    preview_step: float = 0.005,
) -> LagLQRDesign:
    """The discrete LQR of the module docstring and its preview taps (none if the horizon is
    0). With ``model_coil_lag`` false (or tau = 0) the design is on the 4-state quarter car."""
    import numpy as np
    from scipy.linalg import expm, solve_discrete_are

    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 (got {dt})")
    ms, mu = float(corner.sprung_mass), float(corner.unsprung_mass)
    kp, kt = float(corner.spring_stiffness), float(corner.tire_stiffness)
    lag = model_coil_lag and coil_time_constant > 0.0
    n = 5 if lag else 4
    a = np.zeros((n, n))
    b = np.zeros(n)
    g = np.zeros(n)
    a[0, 1], a[0, 3] = 1.0, -1.0
    a[1, 0] = -kp / ms
    a[2, 3] = 1.0
    a[3, 0], a[3, 2] = kp / mu, -kt / mu
    g[2] = -1.0
    # performance outputs z = cz x + dz u: zs'', Ftire = -kt d, travel
    cz = np.zeros((3, n))
    dz = np.zeros(3)
    cz[0, 0] = -kp / ms
    cz[1, 2] = -kt
    cz[2, 0] = 1.0
    if lag:
        tau = float(coil_time_constant)
        a[1, 4], a[3, 4], a[4, 4] = 1.0 / ms, -1.0 / mu, -1.0 / tau
        b[4] = 1.0 / tau
        cz[0, 4] = 1.0 / ms
    else:
        b[1], b[3] = 1.0 / ms, -1.0 / mu
        dz[0] = 1.0 / ms
    # zero-order hold on u and w: one exponential of the augmented matrix
    m = np.zeros((n + 2, n + 2))
    m[:n, :n] = a
    m[:n, n] = b
    m[:n, n + 1] = g
    e = expm(m * dt)
    ad, bd, gd = e[:n, :n], e[:n, n : n + 1], e[:n, n + 1 : n + 2]
    w = np.diag([accel_w, tire_w, travel_w])
    r_u = force_weight * accel_w / ms**2
    q = cz.T @ w @ cz * dt
    nn = (cz.T @ w @ dz)[:, None] * dt
    r = np.array([[float(dz @ w @ dz) + r_u]]) * dt
    p = solve_discrete_are(ad, bd, q, r, s=nn)
    p = 0.5 * (p + p.T)
    h = r + bd.T @ p @ bd
    k = np.linalg.solve(h, bd.T @ p @ ad + nn.T)
    gain = [float(v) for v in k.ravel()]
    if not all(math.isfinite(v) for v in gain):
        raise ValueError("the clipped-optimal design has no finite gain")
    taps: list[float] = []
    if preview_horizon > 0.0:
        a_cl_t = (ad - bd @ k).T
        lvec = np.linalg.solve(h, bd.T).ravel()
        n_fine = max(1, round(preview_horizon / dt))
        per_block = max(1, round(preview_step / dt))
        v = p @ gd  # (A_cl')^j P G
        fine: list[float] = []
        for _ in range(n_fine):
            fine.append(float(lvec @ v.ravel()))
            v = a_cl_t @ v
        # w_{k+j} = rise over the block / block duration: the block's taps sum, / its length
        for s0 in range(0, n_fine, per_block):
            blk = fine[s0 : s0 + per_block]
            taps.append(sum(blk) / (len(blk) * dt))
        preview_step = per_block * dt
    return LagLQRDesign(tuple(gain), tuple(taps), float(preview_step))


class ClippedOptimal(ForceController):
    """``kind: clipped_optimal`` on the Kalman states (see the module docstring).

    ``force(state, t)`` needs the damper force state: the pipeline binds the Kalman estimator's
    known-input force (:meth:`bind_force_source`). ``roughness`` and ``blend`` (0 = first gain,
    1 = last) of the last step are attributes for logging. ``feedforward`` [N] is set by the
    vehicle's preview before the step (0 = none).
    """

    __slots__ = (
        "_designs",
        "_ema_gain",
        "_force_of",
        "_gains",
        "_inv_fstat2",
        "_kt",
        "_lag",
        "_points",
        "blend",
        "feedforward",
        "mean_square",
        "roughness",
    )

    def __init__(
        self,
        corner: CornerConfig,
        cfg: ClippedOptimalConfig,
        accel_weight: float,
        dt: float,
        coil_time_constant: float,
        *,
        preview_horizon: float = 0.0,
    ) -> None:
        super().__init__("clipped_optimal")
        self._lag = cfg.model_coil_lag and coil_time_constant > 0.0
        self._designs = [
            lag_lqr_design(
                corner,
                accel_weight,
                tw,
                cfg.travel_weight,
                cfg.force_weight,
                coil_time_constant,
                dt,
                model_coil_lag=cfg.model_coil_lag,
                preview_horizon=preview_horizon,
                preview_step=cfg.preview_step,
            )
            for tw in cfg.tire_weights
        ]
        kt = float(corner.tire_stiffness)
        self._kt = kt
        # the law reads the tire force, not d: fold -1/kt into the d gain
        self._gains = [self._per_state(d.gain, kt) for d in self._designs]
        self._points = [float(r) for r in cfg.roughness]
        fstat = corner.static_tire_force
        self._inv_fstat2 = 1.0 / (fstat * fstat)
        self._ema_gain = -math.expm1(-dt / cfg.roughness_window)
        self._force_of = _zero
        self.feedforward = 0.0
        self.reset()

    @staticmethod
    def _per_state(gain: Sequence[float], kt: float) -> tuple[float, ...]:
        g = list(gain)
        g[2] = -g[2] / kt
        return tuple(g) + (0.0,) * (5 - len(g))

    @property
    def designs(self) -> list[LagLQRDesign]:
        return list(self._designs)

    def bind_force_source(self, source: object) -> None:
        """``source.damper_force`` [N] is read each step as the force state ``Fd``."""
        cls = type(source)
        prop = getattr(cls, "damper_force", None)
        if isinstance(prop, property) and prop.fget is not None:
            fget = prop.fget
            self._force_of = lambda: fget(source)
        else:
            raise TypeError("the force source needs a damper_force property")

    def reset(self) -> None:
        self.mean_square = 0.0
        self.roughness = 0.0
        self.blend = 0.0
        self.feedforward = 0.0

    def _gain(self, rho: float) -> tuple[float, ...]:
        pts = self._points
        gains = self._gains
        if rho <= pts[0] or len(pts) == 1:
            self.blend = 0.0
            return gains[0]
        if rho >= pts[-1]:
            self.blend = 1.0
            return gains[-1]
        i = 1
        while rho > pts[i]:
            i += 1
        f = (rho - pts[i - 1]) / (pts[i] - pts[i - 1])
        self.blend = (i - 1 + f) / (len(pts) - 1)
        g0, g1 = gains[i - 1], gains[i]
        return tuple(a + f * (b - a) for a, b in zip(g0, g1, strict=True))

    def preview_taps(self) -> tuple[float, ...]:
        """The preview taps of the gain in use (blended like the state gain)."""
        ds = self._designs
        if len(ds) == 1 or self.blend <= 0.0:
            return ds[0].preview_taps
        if self.blend >= 1.0:
            return ds[-1].preview_taps
        x = self.blend * (len(ds) - 1)
        i = min(int(x), len(ds) - 2)
        f = x - i
        t0, t1 = ds[i].preview_taps, ds[i + 1].preview_taps
        return tuple(a + f * (b - a) for a, b in zip(t0, t1, strict=True))

    @property
    def preview_blocks(self) -> int:
        """Number of preview blocks of the design (0 = no preview)."""
        return len(self._designs[0].preview_taps)

    @property
    def preview_step(self) -> float:
        """Duration of one preview block [s]."""
        return self._designs[0].preview_step

    def set_preview(self, rises: Sequence[float]) -> float:
        """The feed-forward [N] of the road rises [m] ahead (one per block, possibly fewer
        than :attr:`preview_blocks`), kept for the next :meth:`force`: ``-sum taps[m] rise[m]``."""
        taps = self.preview_taps()
        ff = 0.0
        for tap, rise in zip(taps, rises, strict=False):
            ff -= tap * rise
        self.feedforward = ff
        return ff

    def force(self, state: CornerState, t: float) -> float:
        ftire = state.tire_force
        ms_ = self.mean_square
        # (Ftire/Fstat)^2, at most 1: the tire cannot pull (Ftire >= -Fstat), and an impact's
        # peak above the static load says little about the road's roughness
        u2 = ftire * ftire * self._inv_fstat2
        ms_ += self._ema_gain * ((u2 if u2 < 1.0 else 1.0) - ms_)
        self.mean_square = ms_
        rho = math.sqrt(ms_)
        self.roughness = rho
        k0, k1, k2, k3, k4 = self._gain(rho)
        u = (
            -(
                k0 * state.travel
                + k1 * state.sprung_velocity
                + k2 * ftire
                + k3 * state.unsprung_velocity
                + (k4 * self._force_of() if self._lag else 0.0)
            )
            + self.feedforward
        )
        # dissipative set: a semi-active damper cannot push along the rattle velocity
        return 0.0 if u * state.rattle_velocity > 0.0 else u


def _zero() -> float:
    return 0.0
