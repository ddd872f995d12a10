"""Steady-state Kalman filter on the corner (quarter-car) model: the ``kalman`` estimator.

Model (thesis Eq 4.1/4.2, tire in contact, gravity removed, states from the static equilibrium)::

    x = [q, zs', d, zu', fe]      q = zs - zu (travel), d = zu - zr (tire deflection)
    q'   = zs' - zu'
    zs'' = (-kp q + Fd + fe) / ms
    d'   = zu' - zr'                                     zr' = K w (Eq 2.27, white)
    zu'' = ( kp q - Fd - kt d) / mu
    fe'  = w_f                                           (unexplained sprung force, random walk)

``Fd`` is a known input: the controller's damper map evaluated at the estimated rattle velocity
and the estimated coil current, i.e. the previously commanded currents through the known
first-order coil lag (``amplifier.coil_time_constant``, discretised exactly like the coil).
``fe`` is the force on the corner's sprung mass that the corner model does not explain: in the
full car the other corners act on it through heave, pitch and roll (the quarter-car ``ms`` is
not the corner's effective mass), and the map's force is computed at an estimated velocity.
It acts on the sprung side only: the wheel's equation ``mu zu'' = kp q - Fd - kt d`` holds at
every corner of any body (measured in docs/control.md: letting ``fe`` act on the wheel too is
2 points better on the quarter car and 21 points worse on the full car). Measurements: the
corner's sprung acceleration ``(-kp q + Fd + fe)/ms`` and the travel ``q``.

Noise covariances (docs/control.md, "Kalman estimator"; none tuned on ride results):

* road: ISO 8608 -2 slope as integrated white noise (Eq 2.27), ``zr' = K w`` with unit one-sided
  white noise and ``K = 2 pi n0 sqrt(Gd(n0) V)`` (:func:`~semiactive.standards.iso8608.
  integrated_white_noise_gain`): two-sided intensity ``K^2 / 2`` [m^2/s], class
  ``estimator.road_class`` at ``estimator.road_speed``;
* accelerometer: ``noise_rms^2 + resolution^2 / 12`` of the sensor spec (docs/hil_sim.md),
  travel likewise (``EstimatorConfig.accel_noise_rms`` etc.);
* ``fe``: random walk whose intensity makes a force error of ``force_error_fraction`` of the
  damper's force scale appear within one wheel-hop period (see ``force_error_intensity``).

The gain is the steady state of the discrete Riccati equation (``scipy.linalg.solve_discrete_are``
at construction, model discretised exactly with ``scipy.linalg.expm``, process noise by Van
Loan's method); the per-cycle work is a fixed affine map on plain floats.

Timing within one control cycle k (as the offline loop and the daemon run it): the sensors
sample at ``t_k``; :meth:`KalmanEstimator.update` corrects the prediction made at ``k-1`` with
them; the controller commands a current; :meth:`KalmanEstimator.commanded` advances the coil
estimate over the coming cycle and predicts the state at ``t_{k+1}`` with the force of that
current at the estimated rattle velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from semiactive.config import CornerConfig, EstimatorConfig
from semiactive.control.estimator import CornerState
from semiactive.standards.iso8608 import integrated_white_noise_gain, road_class_gd0

FloatArray = npt.NDArray[np.float64]

N_STATES = 5
PRECOMPUTED_GAPS = 5
"""Correction gains for samples up to this many cycles apart are computed at construction
(``safety.hold_periods`` default: a 200 Hz sensor at 1 kHz); longer gaps on first use."""
MAX_GAP = 50
"""Longer gaps use this gap's gain (the filter has long forgotten the last sample anyway)."""
STATE_NAMES: tuple[str, ...] = ("travel", "sprung_velocity", "tire_deflection", "unsprung_velocity",
                                "force_error")  # fmt: skip


class ForceMap(Protocol):
    """What the estimator needs of a damper map: ``force(v [m/s], i [A]) -> Fd [N]``."""

    i_max: float

    def force(self, rattle_velocity: float, current: float) -> float: ...


@dataclass(frozen=True)
class KalmanModel:
    """Discrete corner model ``x+ = A x + B Fd + w``, ``y = C x + D Fd + v`` and its
    steady-state filter (``gain`` K, a-priori covariance ``P``, a-posteriori ``P_post``)."""

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    Q: FloatArray
    R: FloatArray
    P: FloatArray
    P_post: FloatArray
    gain: FloatArray
    dt: float


def continuous_model(
    corner: CornerConfig,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(Ac, Bc, Gc, C, D)`` of the corner: ``x' = Ac x + Bc Fd + Gc [zr', w_f]``,
    ``y = [zs'', q] = C x + D Fd``."""
    ms, mu = float(corner.sprung_mass), float(corner.unsprung_mass)
    kp, kt = float(corner.spring_stiffness), float(corner.tire_stiffness)
    ac = np.array(
        [
            [0.0, 1.0, 0.0, -1.0, 0.0],
            [-kp / ms, 0.0, 0.0, 0.0, 1.0 / ms],
            [0.0, 0.0, 0.0, 1.0, 0.0],
            [kp / mu, 0.0, -kt / mu, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.0],
        ]
    )
    bc = np.array([0.0, 1.0 / ms, 0.0, -1.0 / mu, 0.0])
    gc = np.zeros((N_STATES, 2))
    gc[2, 0] = -1.0  # d' = zu' - zr'
    gc[4, 1] = 1.0
    c = np.array([[-kp / ms, 0.0, 0.0, 0.0, 1.0 / ms], [1.0, 0.0, 0.0, 0.0, 0.0]])
    d = np.array([1.0 / ms, 0.0])
    return ac, bc, gc, c, d


def road_input(corner: CornerConfig, dt: float) -> tuple[float, ...]:
    """``int_0^dt e^(Ac s) ds Gc[:, 0]``: the state change per unit road velocity ``zr'``
    [m/s] held over one cycle (zero-order hold, like the damper force)."""
    from scipy.linalg import expm

    ac, _bc, gc, _c, _d = continuous_model(corner)
    n = ac.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = ac
    m[:n, n] = gc[:, 0]
    e = expm(m * dt)
    return tuple(float(v) for v in e[:n, n])


def road_velocity_intensity(road_class: str, speed: float) -> float:
    """Two-sided intensity [m^2/s] of ``zr'`` for an ISO 8608 class at ``speed`` (Eq 2.27)."""
    k = integrated_white_noise_gain(road_class_gd0(road_class), speed)
    return 0.5 * k * k


def force_error_intensity(corner: CornerConfig, est: EstimatorConfig) -> float:
    """Two-sided intensity [N^2/s] of the random walk ``fe``.

    A random walk of intensity ``q`` spreads by ``sqrt(q t)``; requiring a spread of
    ``force_error_fraction * Fstat`` (the static wheel load is the scale of the damper and tire
    forces on a rough road) within one period of the unsprung-mass mode
    ``2 pi / sqrt((kp + kt) / mu)`` gives ``q = (fraction Fstat)^2 / period``.
    """
    wu = math.sqrt((corner.spring_stiffness + corner.tire_stiffness) / corner.unsprung_mass)
    period = 2.0 * math.pi / wu
    scale = est.force_error_fraction * corner.static_tire_force
    return scale * scale / period


def discretise(
    ac: FloatArray, bc: FloatArray, gc: FloatArray, qc: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Zero-order-hold ``A = e^(Ac dt)``, ``B = int e^(Ac s) ds Bc`` and Van Loan's
    ``Q = int e^(Ac s) Gc Qc Gc' e^(Ac' s) ds``."""
    from scipy.linalg import expm

    n = ac.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = ac
    m[:n, n] = bc
    e = expm(m * dt)
    a, b = e[:n, :n], e[:n, n]
    vl = np.zeros((2 * n, 2 * n))
    vl[:n, :n] = -ac
    vl[:n, n:] = gc @ qc @ gc.T
    vl[n:, n:] = ac.T
    f = expm(vl * dt)
    phi22 = f[n:, n:]
    q = phi22.T @ f[:n, n:]
    return a, b, 0.5 * (q + q.T)


def measurement_covariance(est: EstimatorConfig) -> FloatArray:
    """Diagonal R [(m/s^2)^2, m^2]: sensor noise plus uniform quantization (res^2/12)."""
    ra = est.accel_noise_rms**2 + est.accel_resolution**2 / 12.0
    rt = est.travel_noise_rms**2 + est.travel_resolution**2 / 12.0
    return np.diag([ra, rt])


def steady_state_gain(
    a: FloatArray, c: FloatArray, q: FloatArray, r: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(K, P, P_post)``: a-priori P from the filter DARE ``P = A P A' - A P C' (C P C' + R)^-1
    C P A' + Q``, ``K = P C' (C P C' + R)^-1`` and ``P_post = (I - K C) P``."""
    from scipy.linalg import solve_discrete_are

    p = solve_discrete_are(a.T, c.T, q, r)
    p = 0.5 * (p + p.T)
    k = p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
    p_post = (np.eye(a.shape[0]) - k @ c) @ p
    return k, p, p_post


def kalman_model(corner: CornerConfig, est: EstimatorConfig, dt: float) -> KalmanModel:
    """The discrete model and steady-state filter of one corner sampled every ``dt`` s."""
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 (got {dt})")
    ac, bc, gc, c, d = continuous_model(corner)
    qc = np.diag(
        [
            road_velocity_intensity(est.road_class, est.road_speed),
            force_error_intensity(corner, est),
        ]
    )
    a, b, q = discretise(ac, bc, gc, qc, dt)
    r = measurement_covariance(est)
    k, p, p_post = steady_state_gain(a, c, q, r)
    return KalmanModel(a, b, c, d, q, r, p, p_post, k, float(dt))


class KalmanEstimator:
    """``update(zs'', q) -> CornerState`` then ``commanded(i, damper_map)`` once per cycle.

    Same outputs as :class:`~semiactive.control.estimator.CornerEstimator`, from the model
    states: ``rattle_velocity = zs' - zu'``, ``unsprung_accel = (kp q - Fd - kt d)/mu``,
    ``rattle_accel = zs'' - zu''`` of the model, ``tire_force = -kt d`` (Eq 4.3, dynamic part,
    + = extra compression). ``sprung_accel`` is the measured input, as in Fig 4.5.

    The first sample after construction or :meth:`reset` starts the filter at rest with the
    measured travel (no start-up transient from a non-zero travel). Until the first
    :meth:`commanded` the coil current is taken as ``initial_current`` [A].
    """

    __slots__ = (
        "_coef",
        "_coil_gain",
        "_current",
        "_force",
        "_gain_by_gap",
        "_road_in",
        "_since",
        "_x",
        "_xp",
        "coil_time_constant",
        "corner",
        "dt",
        "estimator",
        "initial_current",
        "model",
    )

    def __init__(
        self,
        corner: CornerConfig,
        estimator: EstimatorConfig,
        dt: float,
        coil_time_constant: float,
        initial_current: float = 0.0,
    ) -> None:
        if not coil_time_constant >= 0.0:
            raise ValueError(f"coil_time_constant must be >= 0 s (got {coil_time_constant})")
        self.corner = corner
        self.estimator = estimator
        self.dt = float(dt)
        self.model = kalman_model(corner, estimator, dt)
        self.coil_time_constant = float(coil_time_constant)
        self._coil_gain = (
            1.0 if coil_time_constant == 0.0 else -math.expm1(-self.dt / coil_time_constant)
        )
        self.initial_current = float(initial_current)
        m = self.model
        ms, mu = float(corner.sprung_mass), float(corner.unsprung_mass)
        kp, kt = float(corner.spring_stiffness), float(corner.tire_stiffness)
        self._coef = (
            tuple(float(v) for v in m.A.ravel()),
            tuple(float(v) for v in m.B),
            tuple(float(v) for v in m.gain.ravel()),
            ms, mu, kp, kt,
        )  # fmt: skip
        self._road_in = road_input(corner, self.dt)
        self._gain_by_gap: dict[int, tuple[float, ...]] = {1: self._coef[2]}
        for gap in range(2, PRECOMPUTED_GAPS + 1):
            self._gain_by_gap[gap] = self._gap_gain(gap)
        self.reset()

    def _gap_gain(self, gap: int) -> tuple[float, ...]:
        """Steady-state gain of the filter that corrects every ``gap`` cycles (samples every
        ``gap dt``: the predictions in between compose to the model sampled at ``gap dt``)."""
        m = kalman_model(self.corner, self.estimator, gap * self.dt)
        return tuple(float(v) for v in m.gain.ravel())

    def gain_for_gap(self, gap: int) -> tuple[float, ...]:
        """The correction gain after ``gap`` cycles without a sample (computed once per gap;
        gaps up to :data:`PRECOMPUTED_GAPS` at construction)."""
        g = self._gain_by_gap.get(gap)
        if g is None:
            g = self._gain_by_gap[gap] = self._gap_gain(gap)
        return g

    def reset(self) -> None:
        """Forget the state (the next sample restarts the filter at rest)."""
        self._since = 0
        self._xp: list[float] | None = None
        self._x = [0.0] * N_STATES
        self._current = self.initial_current
        self._force = 0.0

    @property
    def state_vector(self) -> list[float]:
        """A-posteriori ``[q, zs', d, zu', fe]`` of the last :meth:`update`."""
        return list(self._x)

    @property
    def coil_current(self) -> float:
        """Estimated coil current [A] during the coming cycle (after :meth:`commanded`)."""
        return self._current

    @property
    def damper_force(self) -> float:
        """Known-input damper force [N] of the coming cycle (map at the estimated state)."""
        return self._force

    def update(self, sprung_accel: float, travel: float, fresh: bool = True) -> CornerState:
        """Correct the prediction with the sprung acceleration [m/s^2] and travel [m].

        ``fresh`` False: no new sample arrived this cycle, so there is nothing to correct with
        (a held sample is not a measurement): the state is the model's prediction alone. The
        next fresh sample corrects with the steady-state gain of a filter sampled at the
        actual interval (:meth:`gain_for_gap`)."""
        xp = self._xp
        if xp is None:
            # at rest with this travel: the spring force is balanced by fe on the body and
            # by the tire on the wheel, so both model accelerations are zero
            spring = float(self.corner.spring_stiffness) * travel - self._force
            xp = [travel, 0.0, spring / float(self.corner.tire_stiffness), 0.0, spring]
            fresh = True
        _a, _b, k, ms, mu, kp, kt = self._coef
        q, vs, d, vu, fe = xp
        fd = self._force
        if not fresh:
            self._since += 1
        else:
            if self._since:
                k = self.gain_for_gap(min(self._since + 1, MAX_GAP))
                self._since = 0
            e_acc = sprung_accel - (fd + fe - kp * q) / ms
            e_tr = travel - q
            q += k[0] * e_acc + k[1] * e_tr
            vs += k[2] * e_acc + k[3] * e_tr
            d += k[4] * e_acc + k[5] * e_tr
            vu += k[6] * e_acc + k[7] * e_tr
            fe += k[8] * e_acc + k[9] * e_tr
        self._x = [q, vs, d, vu, fe]
        accel_s = (fd + fe - kp * q) / ms
        accel_u = (kp * q - fd - kt * d) / mu
        rv = vs - vu
        return CornerState(sprung_accel, q, vs, rv, accel_s - accel_u, vu, accel_u, -kt * d)

    def commanded(self, current: float, damper_map: ForceMap, road_rise: float = 0.0) -> None:
        """The current [A] commanded this cycle: advance the coil estimate and predict.

        ``road_rise`` [m]: the road's rise under the wheel over the coming cycle when it is
        known (wheelbase preview): a known input of the prediction (``zr'`` = rise / dt held
        over the cycle) instead of part of the road noise."""
        c = self._current
        if current != current:  # NaN: the pipeline sends 0 A then
            current = 0.0
        hi = damper_map.i_max
        target = 0.0 if current < 0.0 else (hi if current > hi else current)
        c += self._coil_gain * (target - c)
        self._current = c
        x = self._x
        fd = damper_map.force(x[1] - x[3], c)
        self._force = fd
        a, b, _k, _ms, _mu, _kp, _kt = self._coef
        x0, x1, x2, x3, x4 = x
        self._xp = [
            a[0] * x0 + a[1] * x1 + a[2] * x2 + a[3] * x3 + a[4] * x4 + b[0] * fd,
            a[5] * x0 + a[6] * x1 + a[7] * x2 + a[8] * x3 + a[9] * x4 + b[1] * fd,
            a[10] * x0 + a[11] * x1 + a[12] * x2 + a[13] * x3 + a[14] * x4 + b[2] * fd,
            a[15] * x0 + a[16] * x1 + a[17] * x2 + a[18] * x3 + a[19] * x4 + b[3] * fd,
            x4,  # random walk: A row 4 is [0 0 0 0 1], B[4] = 0
        ]
        if road_rise:
            w = road_rise / self.dt
            xp = self._xp
            for i, g in enumerate(self._road_in):
                xp[i] += g * w
