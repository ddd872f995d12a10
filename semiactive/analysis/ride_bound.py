"""What physics allows on a random road: passive, fully active and clipped-optimal quarter cars.

The quarter car of Eq 4.1/4.2 (``ms zs'' = -kp q + Fd``, ``mu zu'' = kp q - Fd - kt (zu - zr)``,
``q = zs - zu``) on an ISO 8608 road of waviness w = 2 driven at speed V: the road velocity is
white noise (Eq 2.27, ``zr' = K w`` with ``K = sqrt(Gd(n0) V)`` at the thesis's
``n0 = 1/(2 pi)``; :func:`iso8608.integrated_white_noise_gain`). With the state
``x = [q, zs', zu - zr, zu']`` the road enters only as ``d/dt (zu - zr) = zu' - zr'``, so every
figure is a stationary variance of a linear system driven by white noise:

* a linear passive damper ``Fd = -c (zs' - zu')`` and any linear state feedback ``Fd = -G x``:
  exact H2 norms from the Lyapunov equation ``A X + X A' + Bw q Bw' = 0``;
* comfort is the ISO 2631-1 Wk-weighted sprung acceleration: Wk is rational (four analog
  biquads, :func:`iso2631.wk_analog_sections`), so its eight states are appended to the car's
  and the Wk RMS is exact too (the simulator's digital Wk follows the analog one within 0.1 %
  at 1 kHz);
* the fully active bound: the LQR of ``E[a_wk^2 + eps zs''^2 + r_t Ftire^2 + r_q q^2]`` on the
  car plus the Wk states (a full-state H2 optimum; no preview). ``eps`` (default 1e-3) keeps
  the control weight positive -- Wk is strictly proper, so ``a_wk`` does not contain the force
  -- and costs nothing measurable; :func:`lqr_gain_plain` is the brief's unweighted form
  ``E[zs''^2 + r_t Ftire^2 + r_q q^2]`` on the four car states (the gain
  ``semiactive.control.controllers.lqr_gain`` designs; a test checks they agree);
* clipped optimal: the plain LQR force set to 0 where it would be active (``Fd v > 0``),
  simulated exactly (zero-order hold of the force, exact discretisation of the linear part and
  of the noise) over many paths at once (:func:`simulate_clipped`); optionally with a
  first-order lag on the yield force as a 10 ms MR damper has.

For a w = 2 road every RMS is proportional to ``K``: the gains (in %) do not depend on the road
class or the speed, only the absolute figures do.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
from scipy import linalg, optimize

from semiactive.config import ControllerConfig, CornerConfig
from semiactive.control.controllers import lqr_gain
from semiactive.errors import UserError
from semiactive.standards import iso2631, iso8608

FloatArray = npt.NDArray[np.float64]

COMPROMISE_DAMPINGS: tuple[float, ...] = (1500.0, 2000.0, 2500.0)
"""The thesis's linear passive compromise [N s/m] (section 4.2)."""
DEFAULT_TRAVEL_WEIGHT: float = float(ControllerConfig.model_fields["lqr_travel_weight"].default)
"""Travel weight r_q [1/m^2] of the LQR designs: the shipped ``lqr_travel_weight``."""
ACCEL_EPS = 1e-3
"""Weight of the unweighted ``zs''^2`` beside ``a_wk^2`` in the Wk-weighted LQR."""


class RideBoundError(UserError):
    """A quarter car or road the ride bound cannot be computed for."""


@dataclass(frozen=True)
class LinearQuarterCar:
    """Masses [kg] and stiffnesses [N/m] of one corner (Table 4.1 in config/sts.yaml)."""

    sprung_mass: float
    unsprung_mass: float
    spring_stiffness: float
    tire_stiffness: float

    def __post_init__(self) -> None:
        for name in ("sprung_mass", "unsprung_mass", "spring_stiffness", "tire_stiffness"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise RideBoundError(f"{name.replace('_', ' ')} must be > 0, got {v!r}")

    @classmethod
    def of_corner(cls, corner: CornerConfig) -> LinearQuarterCar:
        return cls(
            float(corner.sprung_mass),
            float(corner.unsprung_mass),
            float(corner.spring_stiffness),
            float(corner.tire_stiffness),
        )

    def matrices(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(A, B, Bw)`` of ``x' = A x + B Fd + Bw zr'`` on ``x = [q, zs', zu - zr, zu']``."""
        ms, mu, kp, kt = (
            self.sprung_mass,
            self.unsprung_mass,
            self.spring_stiffness,
            self.tire_stiffness,
        )
        a = np.array(
            [
                [0.0, 1.0, 0.0, -1.0],
                [-kp / ms, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [kp / mu, 0.0, -kt / mu, 0.0],
            ]
        )
        b = np.array([[0.0], [1.0 / ms], [0.0], [-1.0 / mu]])
        bw = np.array([[0.0], [0.0], [-1.0], [0.0]])
        return a, b, bw

    def accel_row(self) -> tuple[FloatArray, float]:
        """``zs'' = Ca x + Da Fd`` (Eq 4.1)."""
        return np.array([-self.spring_stiffness / self.sprung_mass, 0.0, 0.0, 0.0]), (
            1.0 / self.sprung_mass
        )


def passive_gain(damping: float) -> FloatArray:
    """``G`` of a linear damper ``Fd = -c (zs' - zu') = -G x`` [N s/m]."""
    return np.array([0.0, damping, 0.0, -damping])


def road_velocity_intensity(gd0: float, speed: float) -> float:
    """Two-sided intensity ``q`` [m^2/s] of the white road velocity ``zr' = K w`` (Eq 2.27).

    ``w`` has a unit one-sided PSD, i.e. ``E[w(t) w(t+tau)] = delta(tau) / 2``, so ``q = K^2/2``
    (the simulator's white-noise road draws increments of that variance, roads.py).
    """
    if not (math.isfinite(gd0) and gd0 > 0.0):
        raise RideBoundError(f"road roughness Gd(n0) must be > 0 m^3, got {gd0!r}")
    if not (math.isfinite(speed) and speed > 0.0):
        raise RideBoundError(f"speed must be > 0 m/s, got {speed!r}")
    k = iso8608.integrated_white_noise_gain(gd0, speed)
    return 0.5 * k * k


def class_intensity(road_class: str, speed: float) -> float:
    """:func:`road_velocity_intensity` of an ISO 8608 class (Table 2.4) at ``speed`` [m/s]."""
    return road_velocity_intensity(iso8608.road_class_gd0(road_class), speed)


def wk_state_space() -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """``(Af, Bf, Cf, Df)`` of the analog Wk weighting (band-limited, as the simulator's
    metric): the biquads of :func:`iso2631.wk_analog_sections` in series."""
    af = np.zeros((0, 0))
    bf = np.zeros((0, 1))
    cf = np.zeros((1, 0))
    df = 1.0
    for num, den in iso2631.wk_analog_sections():
        a2, b2, c2, d2 = (np.atleast_2d(m) for m in _biquad_ss(num, den))
        d2s = float(d2[0, 0])
        n = af.shape[0]
        # series: the previous output y1 = cf x1 + df u feeds this section
        af = np.block([[af, np.zeros((n, 2))], [b2 @ cf, a2]])
        bf = np.vstack([bf, b2 * df])
        cf = np.hstack([d2s * cf, c2])
        df = d2s * df
    return af, bf, cf, df


def _biquad_ss(
    num: Sequence[float], den: Sequence[float]
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Controllable canonical form of ``(b0 s^2 + b1 s + b2) / (a0 s^2 + a1 s + a2)``."""
    b0, b1, b2 = (x / den[0] for x in num)
    a1, a2 = den[1] / den[0], den[2] / den[0]
    a = np.array([[0.0, 1.0], [-a2, -a1]])
    b = np.array([[0.0], [1.0]])
    c = np.array([[b2 - b0 * a2, b1 - b0 * a1]])
    return a, b, c, b0


@dataclass(frozen=True)
class Augmented:
    """The car with the Wk states: ``X = [x (4), xf (8)]``, ``X' = A X + B Fd + Bw zr'`` and
    the output rows ``y = C X + D Fd`` for (Wk accel, zs'', Ftire, travel)."""

    a: FloatArray
    b: FloatArray
    bw: FloatArray
    c: FloatArray
    d: FloatArray

    OUTPUTS = ("comfort_wk", "sprung_accel", "tire_force", "travel")

    @classmethod
    def of(cls, car: LinearQuarterCar) -> Augmented:
        a4, b4, bw4 = car.matrices()
        ca, da = car.accel_row()
        af, bf, cf, df = wk_state_space()
        nf = af.shape[0]
        a = np.block([[a4, np.zeros((4, nf))], [bf @ ca[None, :], af]])
        b = np.vstack([b4, bf * da])
        bw = np.vstack([bw4, np.zeros((nf, 1))])
        c = np.zeros((4, 4 + nf))
        d = np.zeros((4, 1))
        c[0, :4] = df * ca
        c[0, 4:] = cf[0]
        d[0, 0] = df * da
        c[1, :4] = ca
        d[1, 0] = da
        c[2, 2] = -car.tire_stiffness
        c[3, 0] = 1.0
        return cls(a, b, bw, c, d)

    @property
    def n(self) -> int:
        return self.a.shape[0]

    def full_gain(self, gain: Sequence[float] | FloatArray) -> FloatArray:
        """A gain on the four car states (or on all states) as a row over ``X``."""
        g = np.asarray(gain, dtype=float).ravel()
        if g.size == self.n:
            return g
        if g.size != 4:
            raise RideBoundError(f"a gain has 4 or {self.n} entries, got {g.size}")
        return np.concatenate([g, np.zeros(self.n - 4)])


@dataclass(frozen=True)
class RideRms:
    """RMS figures of one design on one road."""

    comfort_wk: float
    """Wk-weighted sprung acceleration [m/s^2] (the front's comfort axis)."""
    sprung_accel: float
    """Unweighted sprung acceleration [m/s^2]."""
    tire_force: float
    """Dynamic tire force [N]."""
    travel: float
    """Suspension travel zs - zu [m]."""


def closed_loop_rms(
    car: LinearQuarterCar, gain: Sequence[float] | FloatArray, intensity: float
) -> RideRms:
    """Exact stationary RMS of ``Fd = -G x`` (Lyapunov equation); inf when unstable.

    ``intensity`` is :func:`road_velocity_intensity`.
    """
    aug = Augmented.of(car)
    g = aug.full_gain(gain)[None, :]
    acl = aug.a - aug.b @ g
    if np.max(np.linalg.eigvals(acl).real) >= 0.0:
        return RideRms(math.inf, math.inf, math.inf, math.inf)
    x = linalg.solve_continuous_lyapunov(acl, -intensity * (aug.bw @ aug.bw.T))
    cy = aug.c - aug.d @ g
    var = np.einsum("ij,jk,ik->i", cy, x, cy)
    return RideRms(*(math.sqrt(max(float(v), 0.0)) for v in var))


def passive_rms(car: LinearQuarterCar, damping: float, intensity: float) -> RideRms:
    """RMS of a linear passive damper ``c`` [N s/m]."""
    return closed_loop_rms(car, passive_gain(damping), intensity)


def lqr_gain_plain(
    car: LinearQuarterCar, tire_weight: float, travel_weight: float = DEFAULT_TRAVEL_WEIGHT
) -> FloatArray:
    """LQR of ``E[zs''^2 + r_t Ftire^2 + r_q q^2]`` on the four car states (the gain of
    ``control.controllers.lqr_gain`` with accel weight 1)."""
    corner = CornerConfig(
        sprung_mass=car.sprung_mass,
        unsprung_mass=car.unsprung_mass,
        spring_stiffness=car.spring_stiffness,
        tire_stiffness=car.tire_stiffness,
        x=0.0,
        y=0.0,
    )
    return np.array(lqr_gain(corner, 1.0, tire_weight, travel_weight))


def lqr_gain_wk(
    car: LinearQuarterCar,
    tire_weight: float,
    travel_weight: float = DEFAULT_TRAVEL_WEIGHT,
    accel_eps: float = ACCEL_EPS,
) -> FloatArray:
    """LQR of ``E[a_wk^2 + eps zs''^2 + r_t Ftire^2 + r_q q^2]`` on car and Wk states (12)."""
    if not accel_eps > 0.0:
        raise RideBoundError(
            f"accel_eps must be > 0 (Wk alone gives no control weight), got {accel_eps}"
        )
    aug = Augmented.of(car)
    w = np.diag([1.0, accel_eps, tire_weight, travel_weight])
    q = aug.c.T @ w @ aug.c
    n = aug.c.T @ w @ aug.d
    r = aug.d.T @ w @ aug.d
    p = linalg.solve_continuous_are(aug.a, aug.b, q, r, s=n)
    return np.asarray(np.linalg.solve(r, aug.b.T @ p + n.T), dtype=float).ravel()


@dataclass(frozen=True)
class FrontPoint:
    """One design of a front: its parameter (damping [N s/m] or tire weight [1/N^2])."""

    parameter: float
    rms: RideRms


def passive_sweep(
    car: LinearQuarterCar, intensity: float, dampings: Sequence[float] | None = None
) -> list[FrontPoint]:
    """Linear passive dampers over ``dampings`` (default 100 to 20 000 N s/m, 240 points)."""
    cs = np.geomspace(100.0, 20000.0, 240) if dampings is None else np.asarray(dampings, float)
    return [FrontPoint(float(c), passive_rms(car, float(c), intensity)) for c in cs]


def pareto(points: Sequence[FrontPoint]) -> list[FrontPoint]:
    """The non-dominated points (min comfort, min tire force), by comfort ascending."""
    order = sorted(points, key=lambda p: (p.rms.comfort_wk, p.rms.tire_force))
    out: list[FrontPoint] = []
    best = math.inf
    for p in order:
        if math.isfinite(p.rms.comfort_wk) and p.rms.tire_force < best:
            out.append(p)
            best = p.rms.tire_force
    return out


def comfort_at_tire_force(front: Sequence[FrontPoint], tire_force: float) -> float:
    """Wk comfort of a front [m/s^2] at ``tire_force`` [N] (linear interpolation; nan outside)."""
    pts = sorted(front, key=lambda p: p.rms.tire_force)
    ys = [p.rms.tire_force for p in pts]
    xs = [p.rms.comfort_wk for p in pts]
    if not ys or tire_force < ys[0] or tire_force > ys[-1]:
        return math.nan
    return float(np.interp(tire_force, ys, xs))


def comfort_gain(front: Sequence[FrontPoint], point: RideRms) -> float:
    """Comfort gain [%] of ``point`` at its own tire force against ``front`` (+ = better)."""
    ref = comfort_at_tire_force(front, point.tire_force)
    return 100.0 * (ref - point.comfort_wk) / ref


def matched_tire_weight(
    car: LinearQuarterCar,
    target_tire_force: float,
    intensity: float,
    travel_weight: float = DEFAULT_TRAVEL_WEIGHT,
    *,
    weighting: str = "wk",
) -> float:
    """Tire weight r_t [1/N^2] whose LQR has the RMS tire force ``target_tire_force`` [N].

    ``weighting``: ``wk`` (:func:`lqr_gain_wk`) or ``plain`` (:func:`lqr_gain_plain`).
    """
    design = lqr_gain_wk if weighting == "wk" else lqr_gain_plain

    def miss(log_r: float) -> float:
        g = design(car, math.exp(log_r), travel_weight)
        return math.log(closed_loop_rms(car, g, intensity).tire_force / target_tire_force)

    lo, hi = math.log(1e-12), math.log(1e-2)
    if miss(lo) * miss(hi) > 0.0:
        raise RideBoundError(
            f"no LQR tire weight in [1e-12, 1e-2] 1/N^2 reaches {target_tire_force:.1f} N RMS"
        )
    return math.exp(optimize.brentq(miss, lo, hi, xtol=1e-6))


REFERENCE_DAMPING = 2000.0
"""The compromise the clipped-optimal reference is designed at [N s/m] (thesis section 4.2)."""


@lru_cache(maxsize=64)
def _reference_tire_weight(car: LinearQuarterCar, damping: float, travel_weight: float) -> float:
    q = 1.0  # any road: for w = 2 the matched weight does not depend on the intensity
    target = passive_rms(car, damping, q).tire_force
    return matched_tire_weight(car, target, q, travel_weight, weighting="plain")


def reference_tire_weight(
    corner: CornerConfig,
    damping: float = REFERENCE_DAMPING,
    travel_weight: float = DEFAULT_TRAVEL_WEIGHT,
) -> float:
    """Tire weight r_t [1/N^2] of the clipped-optimal reference: the plain LQR
    (:func:`lqr_gain_plain`) whose active RMS tire force equals the linear damper ``damping``'s
    on a w = 2 road (any class and speed); cached per corner."""
    return _reference_tire_weight(LinearQuarterCar.of_corner(corner), damping, travel_weight)


@dataclass(frozen=True)
class ActivePoint:
    """The active LQR bound at the tire force of a passive damper of ``damping``."""

    damping: float
    passive: RideRms
    tire_weight: float
    active: RideRms
    comfort_gain: float
    """[%] against the passive front at equal tire force."""


def active_bound(
    car: LinearQuarterCar,
    intensity: float,
    dampings: Sequence[float] = COMPROMISE_DAMPINGS,
    travel_weight: float = DEFAULT_TRAVEL_WEIGHT,
    *,
    weighting: str = "wk",
) -> list[ActivePoint]:
    """Comfort gain of the full-state LQR at the tire force of each passive ``damping``."""
    front = pareto(passive_sweep(car, intensity))
    design = lqr_gain_wk if weighting == "wk" else lqr_gain_plain
    out = []
    for c in dampings:
        p = passive_rms(car, c, intensity)
        r = matched_tire_weight(car, p.tire_force, intensity, travel_weight, weighting=weighting)
        act = closed_loop_rms(car, design(car, r, travel_weight), intensity)
        out.append(ActivePoint(c, p, r, act, comfort_gain(front, act)))
    return out


def active_front(
    car: LinearQuarterCar,
    intensity: float,
    tire_weights: Sequence[float] | None = None,
    travel_weight: float = DEFAULT_TRAVEL_WEIGHT,
) -> list[FrontPoint]:
    """The Wk-weighted LQR over ``tire_weights`` (default 1e-9 to 1e-3 1/N^2, 25 points)."""
    rs = np.geomspace(1e-9, 1e-3, 25) if tire_weights is None else np.asarray(tire_weights, float)
    return [
        FrontPoint(
            float(r), closed_loop_rms(car, lqr_gain_wk(car, float(r), travel_weight), intensity)
        )
        for r in rs
    ]


# ---------------------------------------------------------------------------------------------
# clipped optimal: time-domain simulation of the linear car with the clipped force


@dataclass(frozen=True)
class YieldLag:
    """A semi-active damper whose yield force lags (the issue's 10 ms device): ``Fd = -c_off v
    - sign(v) y``, ``y`` following the demanded yield ``max(|F*| - c_off |v|, 0)`` through a
    first-order lag ``time_constant`` [s]; ``|Fd| <= max_force`` [N]. The direction follows the
    rattle velocity at once."""

    time_constant: float = 0.010
    off_damping: float = 400.0
    max_force: float = 3000.0


def _discretise(
    aug: Augmented, dt: float, intensity: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact ZOH ``(Ad, Bd)`` and the noise covariance ``Qd`` over ``dt`` (Van Loan)."""
    n = aug.n
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = aug.a
    m[:n, n:] = aug.b
    e = linalg.expm(m * dt)
    ad, bd = e[:n, :n], e[:n, n:]
    vl = np.zeros((2 * n, 2 * n))
    vl[:n, :n] = -aug.a
    vl[:n, n:] = intensity * (aug.bw @ aug.bw.T)
    vl[n:, n:] = aug.a.T
    f = linalg.expm(vl * dt)
    qd = f[n:, n:].T @ f[:n, n:]
    return ad, bd, 0.5 * (qd + qd.T)


@dataclass(frozen=True)
class ClippedResult:
    """RMS of the clipped law, ratio-corrected with the unclipped LQR on the same noise."""

    rms: RideRms
    raw: RideRms
    """Plain sample RMS (pooled over paths)."""
    rel_stderr: float
    """Standard error of the corrected comfort RMS, relative (from the spread over paths)."""
    active_fraction: float
    """Share of the steps at which the unclipped force would have been active (set to 0)."""


@dataclass(frozen=True)
class ClippedRun:
    """Length and resolution of :func:`simulate_clipped`: ``paths`` independent roads of
    ``warmup + duration`` [s] each, force held over ``dt`` [s], noise from ``seed``."""

    duration: float = 40.0
    warmup: float = 3.0
    dt: float = 2.5e-4
    paths: int = 64
    seed: int = 0

    def __post_init__(self) -> None:
        ok = self.duration > 0.0 and self.warmup >= 0.0 and self.dt > 0.0 and self.paths >= 2
        if not ok:
            raise RideBoundError(
                "a clipped run needs duration > 0 s, warmup >= 0 s, dt > 0 s and paths >= 2"
            )


def simulate_clipped(
    car: LinearQuarterCar,
    gain: Sequence[float] | FloatArray,
    intensity: float,
    run: ClippedRun | None = None,
    *,
    lag: YieldLag | None = None,
) -> ClippedResult:
    """The car with ``Fd = clip(-G x)`` (0 where ``Fd v > 0``), ``paths`` independent roads.

    Exact in the linear part: the force is held over each ``dt`` (zero-order hold) and the road
    noise is the exact integral over the step. The same noise also drives the unclipped LQR,
    whose RMS is known exactly (Lyapunov); each clipped RMS is multiplied by
    ``exact / sampled`` of the unclipped one (a ratio control variate: the two responses are
    strongly correlated, so most of the sampling error cancels).
    """
    run = run or ClippedRun()
    dt, paths = run.dt, run.paths
    aug = Augmented.of(car)
    g = aug.full_gain(gain)
    ad, bd, qd = _discretise(aug, dt, intensity)
    w, v = np.linalg.eigh(qd)
    sq = v * np.sqrt(np.clip(w, 0.0, None))
    rng = np.random.default_rng(run.seed)
    n = aug.n
    xc = np.zeros((n, paths))  # clipped
    xa = np.zeros((n, paths))  # unclipped (control variate)
    n_warm = round(run.warmup / dt)
    n_run = round(run.duration / dt)
    sums_c = np.zeros((4, paths))
    sums_a = np.zeros((4, paths))
    active = 0
    yld = np.zeros(paths)
    decay = math.exp(-dt / lag.time_constant) if lag is not None and lag.time_constant > 0 else 0.0
    for k in range(n_warm + n_run):
        noise = sq @ rng.standard_normal((n, paths))
        rv = xc[1] - xc[3]
        f = -(g @ xc)
        passive = f * rv <= 0.0
        fc = np.where(passive, f, 0.0)
        if lag is not None:
            target = np.where(
                passive, np.maximum(np.abs(f) - lag.off_damping * np.abs(rv), 0.0), 0.0
            )
            yld = target + (yld - target) * decay
            fc = np.clip(-lag.off_damping * rv - np.sign(rv) * yld, -lag.max_force, lag.max_force)
        fa = -(g @ xa)
        if k >= n_warm:
            active += int(np.count_nonzero(~passive))
            yc = aug.c @ xc + aug.d @ fc[None, :]
            ya = aug.c @ xa + aug.d @ fa[None, :]
            sums_c += yc * yc
            sums_a += ya * ya
        xc = ad @ xc + bd @ fc[None, :] + noise
        xa = ad @ xa + bd @ fa[None, :] + noise
    ms_c = sums_c / n_run
    ms_a = sums_a / n_run
    exact = closed_loop_rms(car, g, intensity)
    exact_ms = np.array([exact.comfort_wk, exact.sprung_accel, exact.tire_force, exact.travel]) ** 2
    raw = np.sqrt(ms_c.mean(axis=1))
    corrected = raw * np.sqrt(exact_ms / ms_a.mean(axis=1))
    # spread of the per-path corrected comfort (the ratio per path) -> standard error
    per_path = ms_c[0] / ms_a[0] * exact_ms[0]
    rel = float(np.std(per_path, ddof=1) / math.sqrt(paths) / np.mean(per_path) / 2.0)
    return ClippedResult(
        RideRms(*(float(x) for x in corrected)),
        RideRms(*(float(x) for x in raw)),
        rel,
        active / (n_run * paths),
    )


@dataclass(frozen=True)
class ClippedPoint:
    """The clipped LQR designed at the tire force of the passive ``damping``."""

    damping: float
    tire_weight: float
    result: ClippedResult
    comfort_gain: float
    """[%] against the passive front at the clipped design's own tire force."""


def clipped_bound(
    car: LinearQuarterCar,
    intensity: float,
    dampings: Sequence[float] = COMPROMISE_DAMPINGS,
    travel_weight: float = DEFAULT_TRAVEL_WEIGHT,
    *,
    run: ClippedRun | None = None,
    lag: YieldLag | None = None,
) -> list[ClippedPoint]:
    """The plain LQR matched (active) to each passive damping's tire force, clipped, simulated;
    its comfort gain at its own tire force against the Lyapunov passive front."""
    front = pareto(passive_sweep(car, intensity))
    out = []
    for c in dampings:
        p = passive_rms(car, c, intensity)
        r = matched_tire_weight(car, p.tire_force, intensity, travel_weight, weighting="plain")
        res = simulate_clipped(car, lqr_gain_plain(car, r, travel_weight), intensity, run, lag=lag)
        out.append(ClippedPoint(c, r, res, comfort_gain(front, res.rms)))
    return out
