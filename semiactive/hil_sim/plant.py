"""Vehicle plants: the quarter car of Eq 4.1-4.2 and the 7-DOF full car of thesis Fig 6.1.

Both are stepped in plain Python floats (no numpy per step) at a fixed step, with the same call::

    plant.step(dt, road_inputs, damper_currents, long_accel=0.0, lat_accel=0.0)

``road_inputs`` are the road heights under each wheel [m] at the end of the step (linearly
interpolated from the previous call within sub-steps), ``damper_currents`` the currents the
amplifier drives into each coil [A]; the coil current follows them through a first-order lag
(``AmplifierConfig.coil_time_constant``) inside the plant, clipped to 0..``max_current``. After
a step the plant's public attributes hold the true outputs at the end of the step (sensors read
them): ``heave_accel``, ``roll_rate``, ``pitch_rate``, and per corner ``corner_accel``,
``travel``, ``rattle_velocity``, ``tire_force`` (dynamic), ``in_contact``, ``damper_force``,
``end_stop_force``, ``coil_current``.

End stops (bump stops): beyond a free travel from static equilibrium in compression
(``CornerConfig.bump_stop_compression``) and in extension (``bump_stop_extension``) a
progressive elastic stop acts between body and wheel, in parallel with the spring and damper
(:func:`end_stop_force`); inside the free travel the plant is the thesis's linear one.

Coordinates are the static equilibrium (every coordinate zero at rest, gravity cancelled by the
static preloads), signs as docs/architecture.md: ``travel = zs - zu``, ``Fd`` acts on the sprung
mass, ``Ftire = -kt (zu - zr)`` with lift-off: the contact cannot pull, so ``Ftire >= -Fstat``.

Integration (fixed step, ``substeps`` per call, default one per 1 ms control period):
``method="verlet"`` (default) is velocity Verlet with a velocity predictor for the
velocity-dependent damper force -- one force evaluation per sub-step, second order, within
0.15 % of the analytic gains of Eq 2.5-2.7 up to 10 Hz at 1 ms (the 11 Hz wheel hop has a
period of 90 steps); ``method="rk4"`` is classic RK4, the slower reference. The stiffest
element is the MR damper's yield slope near zero velocity (dF/dv ~ 3e4 N s/m at 4.2 A, a real
eigenvalue ~ 500 1/s with the Table 4.1 masses, h*lambda = 0.5 at 1 ms; the predictor-corrector
is stable up to h*lambda = 2).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

from semiactive.config import CornerConfig, VehicleConfig

Method = Literal["verlet", "rk4"]


class DamperCharacteristic(Protocol):
    """The true damper: ``force(rattle_velocity [m/s], current [A]) -> Fd [N]`` (thesis sign).

    A stateful damper (hysteresis) also has ``advance(dt, rattle_velocity, current)``: the
    plants call it once per step after integrating (``force`` only reads the state)."""

    def force(self, rattle_velocity: float, current: float) -> float: ...


def _advancer(damper: DamperCharacteristic) -> Callable[[float, float, float], None] | None:
    advance = getattr(damper, "advance", None)
    return advance if callable(advance) else None


@dataclass(frozen=True, slots=True)
class LinearDamper:
    """A passive viscous damper ``Fd = -c v`` that ignores the current (Eq 2.1-2.2, ``dp``)."""

    damping: float
    """c [N s/m]."""

    def force(self, rattle_velocity: float, current: float) -> float:
        return -self.damping * rattle_velocity


class CoilLag:
    """First-order lag of the coil currents towards the amplifier outputs, exact per step."""

    __slots__ = ("_dt", "_gain", "current", "max_current", "time_constant")

    def __init__(self, n: int, time_constant: float, max_current: float) -> None:
        if not time_constant >= 0.0:
            raise ValueError(f"coil time constant must be >= 0 s (got {time_constant})")
        self.time_constant = time_constant
        self.max_current = max_current
        self.current: list[float] = [0.0] * n
        self._dt = -1.0
        self._gain = 1.0

    def reset(self, currents: Sequence[float]) -> None:
        """Set the coil currents [A] directly (e.g. settled at the passive current)."""
        self.current[:] = [self._clip(c) for c in currents]

    def _clip(self, c: float) -> float:
        return 0.0 if c < 0.0 else (self.max_current if c > self.max_current else c)

    def advance(self, dt: float, targets: Sequence[float]) -> list[float]:
        """Move the currents towards ``targets`` [A] over ``dt`` [s]; returns them."""
        if dt != self._dt:
            self._dt = dt
            tau = self.time_constant
            self._gain = 1.0 if tau == 0.0 else -math.expm1(-dt / tau)
        g = self._gain
        hi = self.max_current
        cur = self.current
        for k, target in enumerate(targets):
            target = 0.0 if target < 0.0 else (hi if target > hi else target)
            c = cur[k]
            cur[k] = c + (target - c) * g
        return cur


def end_stop_force(
    travel: float, compression: float, extension: float, stiffness: float, progression: float
) -> float:
    """Force of the end stops on the sprung mass [N] at ``travel = zs - zu`` [m] (sign as Fd).

    ``d`` = deflection beyond the free travel (``travel < -compression``: the jounce bumper
    pushes the body up, > 0; ``travel > extension``: the rebound stop pulls it down, < 0);
    ``|F| = stiffness d (1 + (d / progression)^2)``, the progressive curve of an elastomer
    stop (stiffness [N/m], progression [m]); 0 inside the free travel. Elastic only: the
    stop's own hysteresis is not modelled.
    """
    if travel < -compression:
        d = -compression - travel
        r = d / progression
        return stiffness * d * (1.0 + r * r)
    if travel > extension:
        d = travel - extension
        r = d / progression
        return -stiffness * d * (1.0 + r * r)
    return 0.0


def _stop_params(corner: CornerConfig) -> tuple[float, float, float, float]:
    return (
        corner.bump_stop_compression,
        corner.bump_stop_extension,
        corner.bump_stop_stiffness,
        corner.bump_stop_progression,
    )


def _check_substeps(substeps: int, method: str) -> None:
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1 (got {substeps})")
    if method not in ("verlet", "rk4"):
        raise ValueError(f"method must be 'verlet' or 'rk4' (got {method!r})")


class QuarterCar:
    """Two-mass quarter car of Eq 4.1-4.2 with a tire that can lift off (Fig 4.4).

    ``ms zs'' = -kp (zs - zu) + Fd + Fes``;  ``mu zu'' = kp (zs - zu) - Fd - Fes + Ftire``,
    ``Ftire = max(-kt (zu - zr), -Fstat)``, ``Fd = damper.force(zs' - zu', i_coil)``,
    ``Fes = end_stop_force(zs - zu, ...)`` (0 inside the free travel).
    """

    n_corners = 1

    def __init__(
        self,
        corner: CornerConfig,
        damper: DamperCharacteristic,
        coil_time_constant: float = 0.010,
        max_current: float = 4.2,
        substeps: int = 1,
        method: Method = "verlet",
    ) -> None:
        _check_substeps(substeps, method)
        self.corner = corner
        self.damper = damper
        self._advance = _advancer(damper)
        self.substeps = substeps
        self.method: Method = method
        self.ms = corner.sprung_mass
        self.mu = corner.unsprung_mass
        self.kp = corner.spring_stiffness
        self.kt = corner.tire_stiffness
        self.static_tire_force = [corner.static_tire_force]
        self._stop_lo = -corner.bump_stop_compression
        self._stop_hi = corner.bump_stop_extension
        self._stop = _stop_params(corner)
        self.coil = CoilLag(1, coil_time_constant, max_current)
        self.zs = self.vs = self.zu = self.vu = 0.0
        self._zr = 0.0
        self._as = self._au = 0.0
        self.heave_accel = 0.0
        self.roll_rate = 0.0
        self.pitch_rate = 0.0
        self.corner_accel = [0.0]
        self.travel = [0.0]
        self.rattle_velocity = [0.0]
        self.tire_force = [0.0]
        self.in_contact = [True]
        self.damper_force = [0.0]
        self.end_stop_force = [0.0]
        self.coil_current = self.coil.current

    def set_state(self, zs: float, vs: float, zu: float, vu: float, zr: float = 0.0) -> None:
        """Place the plant at a state [m, m/s] (free-response tests); outputs are refreshed."""
        self.zs, self.vs, self.zu, self.vu, self._zr = zs, vs, zu, vu, zr
        self._as, self._au, _, _ = self._accels(zs, vs, zu, vu, zr, self.coil.current[0])
        self._outputs(zr)

    def _accels(
        self, zs: float, vs: float, zu: float, vu: float, zr: float, i: float
    ) -> tuple[float, float, float, float]:
        """(zs'', zu'', Fd, Ftire) at one state; also stores Fd, Ftire and Fes as outputs."""
        fd = self.damper.force(vs - vu, i)
        ft = -self.kt * (zu - zr)
        fstat = self.static_tire_force[0]
        if ft < -fstat:
            ft = -fstat
        tr = zs - zu
        fe = 0.0
        if tr < self._stop_lo or tr > self._stop_hi:
            fe = end_stop_force(tr, *self._stop)
        fs = fd + fe - self.kp * tr
        self.damper_force[0] = fd
        self.end_stop_force[0] = fe
        self.tire_force[0] = ft
        return fs / self.ms, (ft - fs) / self.mu, fd, ft

    def step(
        self,
        dt: float,
        road_inputs: Sequence[float],
        damper_currents: Sequence[float],
        long_accel: float = 0.0,
        lat_accel: float = 0.0,
    ) -> None:
        """Advance ``dt`` [s]; ``long_accel``/``lat_accel`` have no effect on a quarter car."""
        i = self.coil.advance(dt, damper_currents)[0]
        zr_end = road_inputs[0]
        zr0 = self._zr
        n = self.substeps
        h = dt / n
        zs, vs, zu, vu, a_s, a_u = self.zs, self.vs, self.zu, self.vu, self._as, self._au
        acc = self._accels
        if self.method == "verlet":
            hh = 0.5 * h * h
            for k in range(1, n + 1):
                zr = zr_end if k == n else zr0 + (zr_end - zr0) * (k / n)
                zs += h * vs + hh * a_s
                zu += h * vu + hh * a_u
                b_s, b_u, _, _ = acc(zs, vs + h * a_s, zu, vu + h * a_u, zr, i)
                vs += 0.5 * h * (a_s + b_s)
                vu += 0.5 * h * (a_u + b_u)
                a_s, a_u = b_s, b_u
        else:
            for k in range(n):
                za = zr0 + (zr_end - zr0) * (k / n)
                zm = zr0 + (zr_end - zr0) * ((k + 0.5) / n)
                zb = zr0 + (zr_end - zr0) * ((k + 1.0) / n)
                a1, b1, _, _ = acc(zs, vs, zu, vu, za, i)
                vs2, vu2 = vs + 0.5 * h * a1, vu + 0.5 * h * b1
                a2, b2, _, _ = acc(zs + 0.5 * h * vs, vs2, zu + 0.5 * h * vu, vu2, zm, i)
                vs3, vu3 = vs + 0.5 * h * a2, vu + 0.5 * h * b2
                a3, b3, _, _ = acc(zs + 0.5 * h * vs2, vs3, zu + 0.5 * h * vu2, vu3, zm, i)
                vs4, vu4 = vs + h * a3, vu + h * b3
                a4, b4, _, _ = acc(zs + h * vs3, vs4, zu + h * vu3, vu4, zb, i)
                zs += h / 6.0 * (vs + 2.0 * vs2 + 2.0 * vs3 + vs4)
                zu += h / 6.0 * (vu + 2.0 * vu2 + 2.0 * vu3 + vu4)
                vs += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                vu += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            a_s, a_u, _, _ = acc(zs, vs, zu, vu, zr_end, i)
        self.zs, self.vs, self.zu, self.vu, self._as, self._au = zs, vs, zu, vu, a_s, a_u
        self._zr = zr_end
        if self._advance is not None:
            self._advance(dt, vs - vu, i)
        self._outputs(zr_end)

    def _outputs(self, zr: float) -> None:
        self.heave_accel = self._as
        self.corner_accel[0] = self._as
        self.travel[0] = self.zs - self.zu
        self.rattle_velocity[0] = self.vs - self.vu
        self.in_contact[0] = self.tire_force[0] > -self.static_tire_force[0]


class FullCar:
    """7-DOF full car (Fig 6.1): body heave z, pitch theta, roll phi and four wheel heights.

    Corner i at (x_i, y_i) from the CoG moves by ``zs_i = z + y_i phi - x_i theta`` (Eq 5.1 in
    ISO 8855; theta > 0 is nose down, phi > 0 lifts the left side). With the suspension force
    on the body ``Fs_i = -kp_i (zs_i - zu_i) + Fd_i + Fes_i`` (``Fes``: :func:`end_stop_force`)::

        M z''        = sum Fs_i                       M = sum of the corner sprung masses
        Iyy theta''  = sum -x_i Fs_i - M a_x h        a_x > 0 accelerating: squat, nose up
        Ixx phi''    = sum  y_i Fs_i + M a_y h        a_y > 0 turning left: body rolls right
        mu_i zu_i''  = -Fs_i + Ftire_i

    ``h`` is ``body.cog_height``; the inertial moments ``m a h`` of the longitudinal and lateral
    accelerations are what pitch and roll the body in the calibration manoeuvre (section 5.3).
    """

    n_corners = 4

    def __init__(
        self,
        vehicle: VehicleConfig,
        dampers: DamperCharacteristic | Sequence[DamperCharacteristic],
        coil_time_constant: float = 0.010,
        max_current: float = 4.2,
        substeps: int = 1,
        method: Method = "verlet",
    ) -> None:
        _check_substeps(substeps, method)
        corners = vehicle.corner_list()
        self.vehicle = vehicle
        if isinstance(dampers, Sequence):
            self.dampers = list(dampers)
        elif _advancer(dampers) is not None:  # stateful: each corner its own state
            self.dampers = [dampers] + [copy.deepcopy(dampers) for _ in corners[1:]]
        else:
            self.dampers = [dampers] * len(corners)
        if len(self.dampers) != 4:
            raise ValueError("a full car needs four damper characteristics (fl, fr, rl, rr)")
        self._advances = [_advancer(d) for d in self.dampers]
        stateful = [id(d) for d, a in zip(self.dampers, self._advances, strict=True) if a]
        if len(set(stateful)) < len(stateful):
            raise ValueError("a stateful damper cannot be shared by two corners")
        self.substeps = substeps
        self.method: Method = method
        self.x = [c.x for c in corners]
        self.y = [c.y for c in corners]
        self.ms = [c.sprung_mass for c in corners]
        self.mu = [c.unsprung_mass for c in corners]
        self.kp = [c.spring_stiffness for c in corners]
        self.kt = [c.tire_stiffness for c in corners]
        self.mass = sum(self.ms)
        self.pitch_inertia = vehicle.body.pitch_inertia
        self.roll_inertia = vehicle.body.roll_inertia
        self.cog_height = vehicle.body.cog_height
        self.static_tire_force = [c.static_tire_force for c in corners]
        self.coil = CoilLag(4, coil_time_constant, max_current)
        # body: z [m], theta [rad], phi [rad] and rates; wheels zu_i [m], vu_i [m/s]
        self.z = self.vz = self.theta = self.vtheta = self.phi = self.vphi = 0.0
        self.zu = [0.0] * 4
        self.vu = [0.0] * 4
        self._zr = [0.0] * 4
        self.heave_accel = 0.0
        self.pitch_accel = 0.0
        self.roll_accel = 0.0
        self.roll_rate = 0.0
        self.pitch_rate = 0.0
        self.corner_accel = [0.0] * 4
        self.travel = [0.0] * 4
        self.rattle_velocity = [0.0] * 4
        self.tire_force = [0.0] * 4
        self.in_contact = [True] * 4
        self.damper_force = [0.0] * 4
        self.end_stop_force = [0.0] * 4
        self.coil_current = self.coil.current
        self._au = [0.0] * 4
        self._stops = [_stop_params(c) for c in corners]
        # per-corner constants of the hot loop: x, y, kp, kt, -Fstat, 1/mu, damper force
        self._corner_consts = [
            (c.x, c.y, c.spring_stiffness, c.tire_stiffness, -c.static_tire_force,
             1.0 / c.unsprung_mass, d.force)
            for c, d in zip(corners, self.dampers, strict=True)
        ]  # fmt: skip
        self._xy = list(zip(self.x, self.y, strict=True))
        self._mh = self.mass * self.cog_height
        self._inv_mass = 1.0 / self.mass
        self._inv_pitch = 1.0 / self.pitch_inertia
        self._inv_roll = 1.0 / self.roll_inertia

    def set_state(
        self,
        body: Sequence[float],
        zu: Sequence[float],
        vu: Sequence[float] | None = None,
    ) -> None:
        """Place the plant at ``body = (z, vz, theta, vtheta, phi, vphi)`` and wheel heights."""
        self.z, self.vz, self.theta, self.vtheta, self.phi, self.vphi = (float(b) for b in body)
        self.zu[:] = [float(v) for v in zu]
        self.vu[:] = [0.0] * 4 if vu is None else [float(v) for v in vu]
        self._substep(0.0, self._zr, self.coil.current, 0.0, 0.0)
        self._outputs()

    def _substep(
        self,
        h: float,
        zr: Sequence[float],
        cur: Sequence[float],
        long_accel: float,
        lat_accel: float,
    ) -> None:
        """One velocity-Verlet sub-step of ``h`` [s] with a velocity predictor for the damper
        forces, on the whole state; also stores the accelerations (body and ``_au``) and the
        tire/damper forces at its end. ``h = 0`` moves nothing: it evaluates the forces and
        accelerations at the present state (:meth:`set_state`, the RK4 reference).

        One pass per corner does the wheel's predictor, forces and corrector (a wheel's
        acceleration depends on the body only through the predicted body state).
        """
        hh = 0.5 * h * h
        h2 = 0.5 * h
        az, ath, aph = self.heave_accel, self.pitch_accel, self.roll_accel
        vz, vth, vph = self.vz, self.vtheta, self.vphi
        z = self.z + (h * vz + hh * az)
        th = self.theta + (h * vth + hh * ath)
        ph = self.phi + (h * vph + hh * aph)
        # predicted body velocities for the velocity-dependent (damper) forces
        pz, pth, pph = vz + h * az, vth + h * ath, vph + h * aph
        zu, vu, au, fd_out, ft_out = self.zu, self.vu, self._au, self.damper_force, self.tire_force
        fe_out, stops = self.end_stop_force, self._stops
        fsum = my = mx = 0.0
        for k, (xk, yk, kp, kt, fstat, inv_mu, force) in enumerate(self._corner_consts):
            v, a = vu[k], au[k]
            zuk = zu[k] + (h * v + hh * a)
            fd = force(pz + yk * pph - xk * pth - (v + h * a), cur[k])
            tr = z + yk * ph - xk * th - zuk
            stop = stops[k]
            fe = 0.0
            if tr < -stop[0] or tr > stop[1]:
                fe = end_stop_force(tr, *stop)
            fe_out[k] = fe
            fs = fd + fe - kp * tr
            ft = kt * (zr[k] - zuk)
            if ft < fstat:  # lift-off: the contact cannot pull
                ft = fstat
            b = (ft - fs) * inv_mu
            zu[k] = zuk
            vu[k] = v + h2 * (a + b)
            au[k] = b
            fd_out[k] = fd
            ft_out[k] = ft
            fsum += fs
            my -= xk * fs
            mx += yk * fs
        mh = self._mh
        bz = fsum * self._inv_mass
        bth = (my - mh * long_accel) * self._inv_pitch
        bph = (mx + mh * lat_accel) * self._inv_roll
        self.z, self.theta, self.phi = z, th, ph
        self.vz = vz + h2 * (az + bz)
        self.vtheta = vth + h2 * (ath + bth)
        self.vphi = vph + h2 * (aph + bph)
        self.heave_accel, self.pitch_accel, self.roll_accel = bz, bth, bph

    def step(
        self,
        dt: float,
        road_inputs: Sequence[float],
        damper_currents: Sequence[float],
        long_accel: float = 0.0,
        lat_accel: float = 0.0,
    ) -> None:
        """Advance ``dt`` [s] with road heights [m] at the end of the step, amplifier currents
        [A], and the vehicle's longitudinal/lateral acceleration [m/s^2] (ISO 8855 x, y)."""
        if self.method == "rk4":
            self._step_rk4(dt, road_inputs, damper_currents, long_accel, lat_accel)
            return
        cur = self.coil.advance(dt, damper_currents)
        n = self.substeps
        h = dt / n
        zr0 = self._zr
        zr_end = list(road_inputs)
        for s in range(1, n):
            self._substep(
                h,
                [a + (b - a) * (s / n) for a, b in zip(zr0, zr_end, strict=True)],
                cur,
                long_accel,
                lat_accel,
            )
        self._substep(h, zr_end, cur, long_accel, lat_accel)
        self._zr = zr_end
        self._outputs()
        self._advance_dampers(dt, cur)

    def _get(self) -> list[float]:
        return [self.z, self.vz, self.theta, self.vtheta, self.phi, self.vphi, *self.zu, *self.vu]

    def _put(self, s: Sequence[float]) -> None:
        self.z, self.vz, self.theta, self.vtheta, self.phi, self.vphi = s[:6]
        self.zu[:] = s[6:10]
        self.vu[:] = s[10:14]

    def _deriv(
        self, s: Sequence[float], zr: Sequence[float], cur: Sequence[float], ax: float, ay: float
    ) -> list[float]:
        self._put(s)
        self._substep(0.0, zr, cur, ax, ay)
        az, ath, aph = self.heave_accel, self.pitch_accel, self.roll_accel
        return [s[1], az, s[3], ath, s[5], aph, *s[10:14], *self._au]

    def _step_rk4(
        self,
        dt: float,
        road_inputs: Sequence[float],
        damper_currents: Sequence[float],
        ax: float,
        ay: float,
    ) -> None:
        """Reference integrator (slower): classic RK4 on the 14 states."""
        cur = self.coil.advance(dt, damper_currents)
        n = self.substeps
        h = dt / n
        zr0 = list(self._zr)

        def road(frac: float) -> list[float]:
            return [a + (b - a) * frac for a, b in zip(zr0, road_inputs, strict=True)]

        s = self._get()
        for k in range(n):
            ra, rm, rb = road(k / n), road((k + 0.5) / n), road((k + 1.0) / n)
            k1 = self._deriv(s, ra, cur, ax, ay)
            k2 = self._deriv([a + 0.5 * h * b for a, b in zip(s, k1, strict=True)], rm, cur, ax, ay)
            k3 = self._deriv([a + 0.5 * h * b for a, b in zip(s, k2, strict=True)], rm, cur, ax, ay)
            k4 = self._deriv([a + h * b for a, b in zip(s, k3, strict=True)], rb, cur, ax, ay)
            s = [
                a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)
            ]
        self._put(s)
        self._zr = [float(r) for r in road_inputs]
        self._substep(0.0, self._zr, cur, ax, ay)
        self._outputs()
        self._advance_dampers(dt, cur)

    def _advance_dampers(self, dt: float, cur: Sequence[float]) -> None:
        for k, advance in enumerate(self._advances):
            if advance is not None:
                advance(dt, self.rattle_velocity[k], cur[k])

    def _outputs(self) -> None:
        z, th, ph, vz, vth, vph = self.z, self.theta, self.phi, self.vz, self.vtheta, self.vphi
        az, ath, aph = self.heave_accel, self.pitch_accel, self.roll_accel
        self.roll_rate = vph
        self.pitch_rate = vth
        acc, trv, rat, con = self.corner_accel, self.travel, self.rattle_velocity, self.in_contact
        zu, vu, ft, fstat = self.zu, self.vu, self.tire_force, self.static_tire_force
        for k, (x, y) in enumerate(self._xy):
            acc[k] = az + y * aph - x * ath
            trv[k] = z + y * ph - x * th - zu[k]
            rat[k] = vz + y * vph - x * vth - vu[k]
            con[k] = ft[k] > -fstat[k]
