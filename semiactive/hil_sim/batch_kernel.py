"""Compiled (numba) twin of :func:`semiactive.hil_sim.simulate.simulate` for many runs at once.

Every model is the reference's, operation for operation in the same order, so that the twin
gives the same floats (tests/unit/test_sim_batch.py compares every recorded channel):

* plant: :class:`~.plant.QuarterCar` (Eq 4.1-4.2) and :class:`~.plant.FullCar` (Fig 6.1),
  velocity Verlet with the velocity predictor, ``substeps`` per control period, tire lift-off,
  end stops (:func:`~.plant.end_stop_force`), the coil lag (:class:`~.plant.CoilLag`);
* true damper: :class:`~semiactive.control.damper_model.MRDamperCharacteristic` and
  :class:`~semiactive.control.damper_model.HystereticMRDamper` (state ``z`` per corner), times
  the ``map_scale`` of :class:`~.evaluate.ScaledDamper`;
* amplifier: the nominal path of :class:`~.amplifier.SimAmplifier` (a command read at the time
  it is sent: duty = clip((clip(i) - offset) / gain), current = clip(gain duty + offset));
* sensors: :class:`~.sensors.SensorSuite` (due times, bias, noise, quantisation) fed with the
  same standard-normal numbers, pre-drawn by the front end in the same order;
* controller: :class:`~semiactive.control.pipeline.CornerPipeline` /
  :class:`~semiactive.control.pipeline.VehicleController` with the Fig 4.5
  :class:`~semiactive.control.estimator.CornerEstimator`, the laws of
  :mod:`semiactive.control.controllers` named in :data:`.batch_layout.CONTROLLER_IDS`, and the
  default :class:`~semiactive.control.clipped_optimal.ClippedOptimal` on its
  :class:`~semiactive.control.kalman.KalmanEstimator` (no preview), the
  inverse map :meth:`~semiactive.control.damper_map.DamperMap.current_for` and the optional
  exact coil inverse (:func:`~semiactive.control.pipeline.coil_inverse`).

The runs are independent: the kernel loops over them, each over its own time steps (one run's
state stays in registers and L1; no run waits for another). ``cache=True``: the compiled code is
kept next to this file (``__pycache__``) and loads in well under a second after the first time.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from semiactive.hil_sim.batch_layout import (
    CP_AMP_GAIN,
    CP_AMP_OFFSET,
    CP_CO_GAINS,
    CP_CO_INV_FSTAT2,
    CP_CTL_KP,
    CP_CTL_KT,
    CP_CTL_MS,
    CP_CTL_MU,
    CP_CTL_X,
    CP_CTL_Y,
    CP_FSTAT,
    CP_INV_MU,
    CP_KF_A,
    CP_KF_B,
    CP_KP,
    CP_KT,
    CP_MS,
    CP_MU,
    CP_STOP_COMP,
    CP_STOP_EXT,
    CP_STOP_PROG,
    CP_STOP_STIFF,
    CP_X,
    CP_Y,
    CTL_CLIPPED_OPTIMAL,
    CTL_CURRENT,
    CTL_GROUNDHOOK,
    CTL_LINEAR,
    CTL_RAKHEJA_SANKAR,
    CTL_RAKHEJA_SANKAR_ONOFF,
    CTL_SKYHOOK,
    CTL_SKYHOOK_ADD,
    CTL_SKYHOOK_GROUNDHOOK,
    CTL_SKYHOOK_ONOFF,
    KF_MAX_GAP,
    RP_AMP_MAX,
    RP_CO_EMA,
    RP_CO_LAG,
    RP_CO_NPTS,
    RP_CO_PT0,
    RP_COIL_GAIN,
    RP_COIL_MAX,
    RP_COMP_GAIN,
    RP_CTL,
    RP_CTL_P0,
    RP_CTL_P1,
    RP_CTL_P2,
    RP_D_C0,
    RP_D_COMP,
    RP_D_CS,
    RP_D_FY0,
    RP_D_FYS,
    RP_D_ISAT,
    RP_D_NORM,
    RP_D_POW,
    RP_D_SCALE,
    RP_D_V0,
    RP_D_XH,
    RP_D_Z0,
    RP_DELAY,
    RP_DT,
    RP_E_A1,
    RP_E_A2,
    RP_E_B0,
    RP_E_B1,
    RP_E_B2,
    RP_E_C1,
    RP_E_C2,
    RP_INIT_PHI,
    RP_INIT_THETA,
    RP_INIT_Z,
    RP_INV_MASS,
    RP_INV_PITCH,
    RP_INV_ROLL,
    RP_KF_COIL_GAIN,
    RP_KF_I0,
    RP_KF_NGAP,
    RP_MAP,
    RP_MAX_GAP,
    RP_MH,
    RP_N,
    RP_NOISE_START,
    RP_S_ACCEL,
    RP_S_CURRENT,
    RP_S_GYRO,
    RP_S_LOAD,
    RP_S_TRAVEL,
    RP_SUBSTEPS,
    SF_BIAS,
    SF_INV_RES,
    SF_PERIOD,
    SF_RES,
    SF_RMS,
)

NAN = math.nan


# --- models ------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def mr_current_terms(rp: np.ndarray, i_coil: float) -> tuple[float, float]:
    """(Fy(i), c(i)) of MRDamperCharacteristic at the coil current: the current-dependent part
    of the force, the same floats whenever the current is (so a step computes them once)."""
    i = i_coil if i_coil > 0.0 else 0.0
    fy = (
        rp[RP_D_FY0]
        + rp[RP_D_FYS] * (1.0 - math.exp(-((i / rp[RP_D_ISAT]) ** rp[RP_D_POW]))) * rp[RP_D_NORM]
    )
    return fy, rp[RP_D_C0] + rp[RP_D_CS] * i


@njit(cache=True, inline="always")
def mr_force(rp: np.ndarray, v: float, fy: float, c: float, z: float) -> float:
    """True damper force [N] (thesis sign) at rattle velocity ``v`` with the current terms
    ``fy``, ``c`` (:func:`mr_current_terms`); ``z`` is the hysteresis state (ignored without
    hysteresis): MRDamperCharacteristic.force / HystereticMRDamper.force, times the map-scale
    perturbation."""
    t = math.tanh(v / rp[RP_D_V0])
    k = 1.0 - rp[RP_D_COMP] * (1.0 - t)
    # HystereticMRDamper: the yield state z in place of tanh(v / v0)
    y = z if rp[RP_D_XH] > 0.0 else t
    return rp[RP_D_SCALE] * (-k * (fy * y + c * v))


@njit(cache=True, inline="always")
def hysteresis_advance(rp: np.ndarray, z: float, v: float, dt: float) -> float:
    """HystereticMRDamper.advance: the yield state after a step at rattle velocity ``v``."""
    target = math.tanh(v / rp[RP_D_V0])
    g = math.exp(-abs(v) * dt / rp[RP_D_XH])
    return target + (z - target) * g


@njit(cache=True, inline="always")
def end_stop(
    travel: float, compression: float, extension: float, stiffness: float, progression: float
) -> float:
    """plant.end_stop_force."""
    if travel < -compression:
        d = -compression - travel
        r = d / progression
        return stiffness * d * (1.0 + r * r)
    if travel > extension:
        d = travel - extension
        r = d / progression
        return -stiffness * d * (1.0 + r * r)
    return 0.0


@njit(cache=True, inline="always")
def amplifier_current(i: float, gain: float, offset: float, m: float) -> float:
    """SimAmplifier.drive on the nominal path (command read when sent): the drive current."""
    i = 0.0 if i < 0.0 else m if i > m else i
    d = (i - offset) / gain
    d = 0.0 if d < 0.0 else 1.0 if d > 1.0 else d
    c = gain * d + offset
    return 0.0 if c < 0.0 else m if c > m else c


@njit(cache=True, inline="always")
def stream_due(t: float, next_due: float, period: float) -> tuple[bool, float]:
    """_Stream.due: (sampled now, the next due time)."""
    if t + 1e-6 < next_due:
        return False, next_due
    nd = next_due + period
    return True, (nd if nd > t else t + period)


@njit(cache=True, inline="always")
def measure(rp: np.ndarray, base: int, x: float, noise: np.ndarray, pos: int) -> tuple[float, int]:
    """_Stream.measure of ``x``: bias, noise (the next pre-drawn number), quantisation."""
    y = x + rp[base + SF_BIAS]
    rms = rp[base + SF_RMS]
    if rms != 0.0:
        y += rms * noise[pos]
        pos += 1
    inv = rp[base + SF_INV_RES]
    if inv != 0.0:
        y = math.floor(y * inv + 0.5) * rp[base + SF_RES]
    return y, pos


@njit(cache=True, inline="always")
def bisect_right(a: np.ndarray, n: int, x: float) -> int:
    """bisect.bisect_right on ``a[:n]``."""
    lo = 0
    hi = n
    while lo < hi:
        mid = (lo + hi) // 2
        if x < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True)
def current_for(
    vel: np.ndarray,
    inv_dv: np.ndarray,
    cols: np.ndarray,
    cur: np.ndarray,
    nv: int,
    ncur: int,
    i_max: float,
    v: float,
    f: float,
) -> float:
    """DamperMap.current_for: coil current [A] realising force ``f`` at velocity ``v``
    (``cols[j, k]`` = |force| of velocity ``j`` and current ``k``)."""
    if v != v or f != f:
        return 0.0
    if f * v > 0.0 or f == 0.0 or v == 0.0:
        return 0.0
    j, w = map_cell(vel, inv_dv, nv, v)
    return current_in_cell(cols, cur, ncur, i_max, f, j, w)


@njit(cache=True, inline="always")
def map_cell(vel: np.ndarray, inv_dv: np.ndarray, nv: int, v: float) -> tuple[int, float]:
    """DamperMap._cell: the velocity cell ``j`` of ``v`` and its weight ``w`` (edge-clamped)."""
    if v <= vel[0]:
        return 0, 0.0
    if v >= vel[nv - 1]:
        return nv - 2, 1.0
    j = bisect_right(vel, nv, v) - 1
    return j, (v - vel[j]) * inv_dv[j]


@njit(cache=True, inline="always")
def current_in_cell(
    cols: np.ndarray,
    cur: np.ndarray,
    ncur: int,
    i_max: float,
    f: float,
    j: int,
    w: float,
) -> float:
    """The rest of :func:`current_for` once the demand ``f`` is known to be dissipative and
    non-zero at a non-zero velocity whose cell is ``(j, w)`` (:func:`map_cell`)."""
    demand = -f if f < 0.0 else f
    a = cols[j]
    b = cols[j + 1]
    f_lo = a[0] + w * (b[0] - a[0])
    if demand <= f_lo:
        return 0.0
    top = ncur - 1
    f_hi = a[top] + w * (b[top] - a[top])
    if demand >= f_hi:
        return i_max
    ka = bisect_right(a, ncur, demand)
    kb = bisect_right(b, ncur, demand)
    lo = (ka if ka < kb else kb) - 1
    hi = ka if ka > kb else kb
    if lo > 0:
        f_lo = a[lo] + w * (b[lo] - a[lo])
    else:
        lo = 0
    if hi < top:
        f_hi = a[hi] + w * (b[hi] - a[hi])
    else:
        hi = top
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        fm = a[mid] + w * (b[mid] - a[mid])
        if fm <= demand:
            lo = mid
            f_lo = fm
        else:
            hi = mid
            f_hi = fm
    if f_hi <= f_lo:
        return cur[hi]
    i = cur[lo] + (demand - f_lo) / (f_hi - f_lo) * (cur[hi] - cur[lo])
    return i if 0.0 <= i <= i_max else (0.0 if not i > 0.0 else i_max)


@njit(cache=True, inline="always")
def passive_clip(force: float, rattle_velocity: float) -> float:
    return 0.0 if force * rattle_velocity > 0.0 else force


@njit(cache=True)
def force_law(
    cid: int,
    p0: float,
    p1: float,
    p2: float,
    kp: float,
    sprung_accel: float,
    travel: float,
    sprung_velocity: float,
    rattle_velocity: float,
    unsprung_velocity: float,
) -> float:
    """The force laws of semiactive.control.controllers [N], passivity-clipped as there."""
    rv = rattle_velocity
    if cid == CTL_LINEAR:
        return passive_clip(-p0 * rv, rv)
    if cid == CTL_SKYHOOK:
        return passive_clip(-p0 * sprung_velocity, rv)
    if cid == CTL_SKYHOOK_ADD:
        a = sprung_accel
        v = sprung_velocity
        d = p2 if a * a <= p0 * p0 * v * v else p1
        return passive_clip(-d * rv, rv)
    if cid == CTL_GROUNDHOOK:
        return passive_clip(p0 * unsprung_velocity, rv)
    if cid == CTL_SKYHOOK_ONOFF:
        f = -(p2 if sprung_velocity * rv >= 0.0 else p1) * rv
        return passive_clip(f, rv)
    if cid == CTL_RAKHEJA_SANKAR:
        return passive_clip(kp * travel, rv)
    if cid == CTL_RAKHEJA_SANKAR_ONOFF:
        f = -(p2 if travel * rv <= 0.0 else p1) * rv
        return passive_clip(f, rv)
    if cid == CTL_SKYHOOK_GROUNDHOOK:
        sky = passive_clip(-p1 * sprung_velocity, rv)
        gnd = passive_clip(p2 * unsprung_velocity, rv)
        return passive_clip(p0 * sky + (1.0 - p0) * gnd, rv)
    return NAN


@njit(cache=True, inline="always")
def force_in_cell(
    fcols: np.ndarray,
    cur: np.ndarray,
    ncur: int,
    i_max: float,
    current: float,
    j: int,
    w: float,
) -> float:
    """DamperMap.force: the map's force [N] at ``current`` in the velocity cell ``(j, w)``
    (:func:`map_cell`; bilinear, ``fcols[j, k]`` = signed force of velocity ``j``, current
    ``k``)."""
    a = fcols[j]
    b = fcols[j + 1]
    if current <= 0.0:
        k = 0
        u = 0.0
    elif current >= i_max:
        k = ncur - 2
        u = 1.0
    else:
        k = bisect_right(cur, ncur, current) - 1
        u = (current - cur[k]) / (cur[k + 1] - cur[k])
    lo = a[k] + w * (b[k] - a[k])
    hi = a[k + 1] + w * (b[k + 1] - a[k + 1])
    return lo + u * (hi - lo)


@njit(cache=True, inline="always")
def clipped_optimal_control(
    rp: np.ndarray,
    cp: np.ndarray,
    est: np.ndarray,
    kf_gain: np.ndarray,
    fresh: bool,
    sprung_accel: float,
    travel: float,
    map_vel: np.ndarray,
    map_inv_dv: np.ndarray,
    map_cols: np.ndarray,
    map_fcols: np.ndarray,
    map_cur: np.ndarray,
    nv: int,
    ncur: int,
    i_max: float,
    out: np.ndarray,
) -> int:
    """CornerPipeline.step_with_map with ``clipped_optimal`` on its KalmanEstimator (no
    preview: no feed-forward, no known road rise). ``est`` holds the prediction (0..4), a
    has-prediction flag (5), the a-posteriori state (6..10), the cycles since the last fresh
    sample (11), the coil-current estimate (12), the known-input damper force (13), the
    roughness mean square (14) and the coil-inverse state (15); ``kf_gain[g - 1]`` the
    correction gain after a g-cycle gap. ``out`` gets (current, force demand, estimated tire
    force, gain blend, roughness). Returns 0, or the run's failure (its ``status``): 2 a
    sample gap without a packed gain, 3 a NaN estimate (the reference fails there too)."""
    kp = cp[CP_CTL_KP]
    kt = cp[CP_CTL_KT]
    ms = cp[CP_CTL_MS]
    fd = est[13]
    # KalmanEstimator.update
    if est[5] == 0.0:
        # at rest with this travel: the spring force is balanced by fe and by the tire
        spring = kp * travel - fd
        q, vs, d, vu, fe = travel, 0.0, spring / kt, 0.0, spring
        fresh = True
    else:
        q, vs, d, vu, fe = est[0], est[1], est[2], est[3], est[4]
    if not fresh:
        est[11] += 1.0
    else:
        row = 0
        if est[11] != 0.0:
            gap = int(est[11]) + 1
            row = (gap if gap < KF_MAX_GAP else KF_MAX_GAP) - 1
            est[11] = 0.0
        if row >= int(rp[RP_KF_NGAP]):
            return 2
        k = kf_gain[row]
        e_acc = sprung_accel - (fd + fe - kp * q) / ms
        e_tr = travel - q
        q += k[0] * e_acc + k[1] * e_tr
        vs += k[2] * e_acc + k[3] * e_tr
        d += k[4] * e_acc + k[5] * e_tr
        vu += k[6] * e_acc + k[7] * e_tr
        fe += k[8] * e_acc + k[9] * e_tr
    est[6], est[7], est[8], est[9], est[10] = q, vs, d, vu, fe
    rv = vs - vu
    if rv != rv:
        return 3  # the reference's map lookup fails on a NaN velocity
    ftire = -kt * d
    # ClippedOptimal.force
    ms_ = est[14]
    u2 = ftire * ftire * cp[CP_CO_INV_FSTAT2]
    ms_ += rp[RP_CO_EMA] * ((u2 if u2 < 1.0 else 1.0) - ms_)
    est[14] = ms_
    rho = math.sqrt(ms_)
    npts = int(rp[RP_CO_NPTS])
    g = CP_CO_GAINS
    if rho <= rp[RP_CO_PT0] or npts == 1:
        blend = 0.0
        k0, k1, k2, k3, k4 = cp[g], cp[g + 1], cp[g + 2], cp[g + 3], cp[g + 4]
    elif rho >= rp[RP_CO_PT0 + npts - 1]:
        blend = 1.0
        g += 5 * (npts - 1)
        k0, k1, k2, k3, k4 = cp[g], cp[g + 1], cp[g + 2], cp[g + 3], cp[g + 4]
    else:
        i = 1
        while rho > rp[RP_CO_PT0 + i]:
            i += 1
        p_lo = rp[RP_CO_PT0 + i - 1]
        f = (rho - p_lo) / (rp[RP_CO_PT0 + i] - p_lo)
        blend = (i - 1 + f) / (npts - 1)
        a = g + 5 * (i - 1)
        b = a + 5
        k0 = cp[a] + f * (cp[b] - cp[a])
        k1 = cp[a + 1] + f * (cp[b + 1] - cp[a + 1])
        k2 = cp[a + 2] + f * (cp[b + 2] - cp[a + 2])
        k3 = cp[a + 3] + f * (cp[b + 3] - cp[a + 3])
        k4 = cp[a + 4] + f * (cp[b + 4] - cp[a + 4])
    lag_term = k4 * fd if rp[RP_CO_LAG] != 0.0 else 0.0
    feedforward = 0.0  # no preview
    u = -(k0 * q + k1 * vs + k2 * ftire + k3 * vu + lag_term) + feedforward
    force = 0.0 if u * rv > 0.0 else u
    # CornerPipeline.step_with_map: the inverse map, the optional coil inverse
    # the map's velocity cell of rv: the inverse map and the known-input force share it
    j, w = map_cell(map_vel, map_inv_dv, nv, rv)
    current = 0.0
    if force == force and not (force * rv > 0.0 or force == 0.0 or rv == 0.0):
        current = current_in_cell(map_cols, map_cur, ncur, i_max, force, j, w)
    cg = rp[RP_COMP_GAIN]
    if cg > 0.0:  # pipeline.coil_inverse
        coil = est[15]
        uc = coil + (current - coil) / cg
        current = 0.0 if not uc > 0.0 else (i_max if uc > i_max else uc)
        est[15] = coil + cg * (current - coil)
    # KalmanEstimator.commanded: the coil estimate, the known-input force, the prediction
    c = est[12]
    cmd = current
    if cmd != cmd:
        cmd = 0.0
    target = 0.0 if cmd < 0.0 else (i_max if cmd > i_max else cmd)
    c += rp[RP_KF_COIL_GAIN] * (target - c)
    est[12] = c
    fdn = force_in_cell(map_fcols, map_cur, ncur, i_max, c, j, w)  # at x[1] - x[3] = rv
    est[13] = fdn
    A = CP_KF_A
    B = CP_KF_B
    x0, x1, x2, x3, x4 = q, vs, d, vu, fe
    est[0] = (
        cp[A] * x0 + cp[A + 1] * x1 + cp[A + 2] * x2 + cp[A + 3] * x3 + cp[A + 4] * x4
        + cp[B] * fdn
    )  # fmt: skip
    est[1] = (
        cp[A + 5] * x0 + cp[A + 6] * x1 + cp[A + 7] * x2 + cp[A + 8] * x3 + cp[A + 9] * x4
        + cp[B + 1] * fdn
    )  # fmt: skip
    est[2] = (
        cp[A + 10] * x0 + cp[A + 11] * x1 + cp[A + 12] * x2 + cp[A + 13] * x3 + cp[A + 14] * x4
        + cp[B + 2] * fdn
    )  # fmt: skip
    est[3] = (
        cp[A + 15] * x0 + cp[A + 16] * x1 + cp[A + 17] * x2 + cp[A + 18] * x3 + cp[A + 19] * x4
        + cp[B + 3] * fdn
    )  # fmt: skip
    est[4] = x4  # random walk: A row 4 is [0 0 0 0 1], B[4] = 0
    est[5] = 1.0
    out[0] = current
    out[1] = force
    out[2] = ftire
    out[3] = blend
    out[4] = rho
    return 0


# --- the control core of one corner ------------------------------------------------------------


@njit(cache=True)
def corner_control(
    rp: np.ndarray,
    cp: np.ndarray,
    est: np.ndarray,
    gap_coefs: np.ndarray,
    kf_gain: np.ndarray,
    fresh: bool,
    sprung_accel: float,
    travel: float,
    map_vel: np.ndarray,
    map_inv_dv: np.ndarray,
    map_cols: np.ndarray,
    map_fcols: np.ndarray,
    map_cur: np.ndarray,
    nv: int,
    ncur: int,
    i_max: float,
    out: np.ndarray,
) -> int:
    """CornerPipeline.step_with_map (``clipped_optimal``: :func:`clipped_optimal_control`,
    whose failure code it returns; else 0) with the Fig 4.5 estimator. ``est`` holds the
    filter states (wt1 wt2 wa1 wa2 s1 s2), the primed flag, the coil-inverse state, the
    cycles since the last fresh sample, a has-estimate flag and the last estimate (rattle
    velocity, sprung velocity, tire force, sprung accel, travel); ``gap_coefs[g - 1]`` the
    filters of a g-cycle interval; ``out`` gets (current, force demand, estimated tire force,
    0, 0)."""
    if int(rp[RP_CTL]) == CTL_CLIPPED_OPTIMAL:
        return clipped_optimal_control(
            rp,
            cp,
            est,
            kf_gain,
            fresh,
            sprung_accel,
            travel,
            map_vel,
            map_inv_dv,
            map_cols,
            map_fcols,
            map_cur,
            nv,
            ncur,
            i_max,
            out,
        )
    max_gap = int(rp[RP_MAX_GAP])
    if max_gap > 0 and not fresh and est[9] != 0.0:
        # no new sample: the last estimate is held (CornerEstimator.update, fresh False)
        est[8] += 1.0
        rattle_velocity, sprung_velocity, tire_force = est[10], est[11], est[12]
        sprung_accel, travel = est[13], est[14]
    else:
        rattle_velocity, sprung_velocity, tire_force = update_estimator(
            rp, cp, est, gap_coefs, max_gap, sprung_accel, travel
        )
    control_law(
        rp,
        cp,
        est,
        sprung_accel,
        travel,
        sprung_velocity,
        rattle_velocity,
        tire_force,
        map_vel,
        map_inv_dv,
        map_cols,
        map_cur,
        nv,
        ncur,
        i_max,
        out,
    )
    return 0


@njit(cache=True, inline="always")
def update_estimator(
    rp: np.ndarray,
    cp: np.ndarray,
    est: np.ndarray,
    gap_coefs: np.ndarray,
    max_gap: int,
    sprung_accel: float,
    travel: float,
) -> tuple[float, float, float]:
    """CornerEstimator.update on a fresh sample: (rattle velocity, sprung velocity, tire
    force); the filters are those of the interval since the last fresh sample."""
    gap = int(est[8]) + 1
    est[8] = 0.0
    row = 0
    if gap > 1:
        row = (gap if gap < max_gap else max_gap) - 1
    co = gap_coefs[row]
    a1, a2, g0, g1, g2 = co[0], co[1], co[2], co[3], co[4]
    b0, b1, b2, c1, c2 = co[5], co[6], co[7], co[8], co[9]
    if est[6] == 0.0:  # CornerEstimator._rest_state (the 1-cycle design): inputs constant
        la1, la2 = rp[RP_E_A1], rp[RP_E_A2]
        hb0, hb1, hb2, hc1, hc2 = rp[RP_E_B0], rp[RP_E_B1], rp[RP_E_B2], rp[RP_E_C1], rp[RP_E_C2]
        wt = travel / (1.0 + la1 + la2)
        wa = sprung_accel / (1.0 + la1 + la2)
        y = (hb0 + hb1 + hb2) / (1.0 + hc1 + hc2) * sprung_accel
        s2 = hb2 * sprung_accel - hc2 * y
        est[0] = wt
        est[1] = wt
        est[2] = wa
        est[3] = wa
        est[4] = hb1 * sprung_accel - hc1 * y + s2
        est[5] = s2
        est[6] = 1.0
    wt1, wt2, wa1, wa2, s1, s2 = est[0], est[1], est[2], est[3], est[4], est[5]
    wt = travel - a1 * wt1 - a2 * wt2
    rattle_velocity = g1 * (wt - wt2)
    rattle_accel = g2 * (wt - 2.0 * wt1 + wt2)
    wa = sprung_accel - a1 * wa1 - a2 * wa2
    accel_lp = g0 * (wa + 2.0 * wa1 + wa2)
    sprung_velocity = b0 * sprung_accel + s1
    est[0] = wt
    est[1] = wt1
    est[2] = wa
    est[3] = wa1
    est[4] = b1 * sprung_accel - c1 * sprung_velocity + s2
    est[5] = b2 * sprung_accel - c2 * sprung_velocity
    unsprung_accel = accel_lp - rattle_accel
    tire_force = cp[CP_CTL_MS] * accel_lp + cp[CP_CTL_MU] * unsprung_accel
    est[9] = 1.0
    est[10], est[11], est[12] = rattle_velocity, sprung_velocity, tire_force
    est[13], est[14] = sprung_accel, travel
    return rattle_velocity, sprung_velocity, tire_force


@njit(cache=True, inline="always")
def control_law(
    rp: np.ndarray,
    cp: np.ndarray,
    est: np.ndarray,
    sprung_accel: float,
    travel: float,
    sprung_velocity: float,
    rattle_velocity: float,
    tire_force: float,
    map_vel: np.ndarray,
    map_inv_dv: np.ndarray,
    map_cols: np.ndarray,
    map_cur: np.ndarray,
    nv: int,
    ncur: int,
    i_max: float,
    out: np.ndarray,
) -> None:
    """The controller, the inverse map and the coil inverse of CornerPipeline.step_with_map."""
    cid = int(rp[RP_CTL])
    if cid == CTL_CURRENT:
        force = NAN
        current = rp[RP_CTL_P0]
        if not current > 0.0:
            current = 0.0
        elif current > i_max:
            current = i_max
    else:
        force = force_law(
            cid,
            rp[RP_CTL_P0],
            rp[RP_CTL_P1],
            rp[RP_CTL_P2],
            cp[CP_CTL_KP],
            sprung_accel,
            travel,
            sprung_velocity,
            rattle_velocity,
            sprung_velocity - rattle_velocity,
        )
        current = current_for(
            map_vel, map_inv_dv, map_cols, map_cur, nv, ncur, i_max, rattle_velocity, force
        )
        g = rp[RP_COMP_GAIN]
        if g > 0.0:  # pipeline.coil_inverse
            coil = est[7]
            u = coil + (current - coil) / g
            current = 0.0 if not u > 0.0 else (i_max if u > i_max else u)
            est[7] = coil + g * (current - coil)
    out[0] = current
    out[1] = force
    out[2] = tire_force
    out[3] = 0.0
    out[4] = 0.0


# --- noise bookkeeping ---------------------------------------------------------------------------


@njit(cache=True)
def noise_count(rp: np.ndarray, n_corners: int) -> int:
    """How many standard-normal numbers SensorSuite draws over the run's cycles."""
    dt = rp[RP_DT]
    n = int(rp[RP_N])
    bases = (RP_S_ACCEL, RP_S_GYRO, RP_S_TRAVEL, RP_S_LOAD, RP_S_CURRENT)
    per = (1, 2 if n_corners > 1 else 0, n_corners, n_corners, n_corners)
    total = 0
    for s in range(5):
        base = bases[s]
        if rp[base + SF_RMS] == 0.0 or per[s] == 0:
            continue
        period = rp[base + SF_PERIOD]
        nd = 0.0
        count = 0
        for k in range(n):
            hit, nd = stream_due(k * dt, nd, period)
            if hit:
                count += 1
        total += count * per[s]
    return total


# --- the quarter car -----------------------------------------------------------------------------


@njit(cache=True)
def run_quarter(
    run_params: np.ndarray,
    corner_params: np.ndarray,
    gap_coefs: np.ndarray,
    kf_gains: np.ndarray,
    road: np.ndarray,
    noise: np.ndarray,
    map_vel: np.ndarray,
    map_inv_dv: np.ndarray,
    map_cols: np.ndarray,
    map_fcols: np.ndarray,
    map_cur: np.ndarray,
    map_sizes: np.ndarray,
    map_imax: np.ndarray,
    slots: np.ndarray,
    rec: np.ndarray,
    body: np.ndarray,
    status: np.ndarray,
) -> None:
    """Quarter-car runs: ``road[r, k, 0]`` the road height at ``k dt`` [m]; the histories go to
    ``rec[r, slots[ch], k, 0]`` (channels with ``slots[ch] >= 0``) and, if ``body`` has four
    rows, ``body[r, :, k]`` (batch_layout.BODY_RECORDED). ``status[r]``: 1 when a
    current went NaN (the reference raises there), else clipped_optimal_control's code."""
    res = np.zeros(5)
    est = np.zeros(16)
    record_body = body.shape[1] == 4
    for r in range(run_params.shape[0]):
        rp = run_params[r]
        cp = corner_params[r, 0]
        n = int(rp[RP_N])
        dt = rp[RP_DT]
        nsub = int(rp[RP_SUBSTEPS])
        delay = int(rp[RP_DELAY])
        m = int(rp[RP_MAP])
        nv, ncur = map_sizes[m, 0], map_sizes[m, 1]
        mvel, minv, mcols, mcur = map_vel[m], map_inv_dv[m], map_cols[m], map_cur[m]
        mfcols = map_fcols[m]
        i_max = map_imax[m]
        ms, mu, kp, kt, fstat = cp[CP_MS], cp[CP_MU], cp[CP_KP], cp[CP_KT], cp[CP_FSTAT]
        stop_c, stop_e = cp[CP_STOP_COMP], cp[CP_STOP_EXT]
        stop_k, stop_p = cp[CP_STOP_STIFF], cp[CP_STOP_PROG]
        stop_lo, stop_hi = -stop_c, stop_e
        gain, offset, amp_max = cp[CP_AMP_GAIN], cp[CP_AMP_OFFSET], rp[RP_AMP_MAX]
        coil_g, coil_max = rp[RP_COIL_GAIN], rp[RP_COIL_MAX]
        hyst = rp[RP_D_XH] > 0.0
        commands = np.zeros(delay + 1)
        est[:] = 0.0
        est[12] = rp[RP_KF_I0]  # KalmanEstimator.reset: the coil at initial_current
        pos = int(rp[RP_NOISE_START])
        # plant state and outputs (QuarterCar.__init__)
        zs = vs = zu = vu = 0.0
        a_s = a_u = 0.0
        zr_prev = 0.0
        coil = 0.0
        z = rp[RP_D_Z0]
        fy, cv = mr_current_terms(rp, coil)
        last_i = coil
        fd = ft = fe = 0.0
        travel = rattle = 0.0
        in_contact = 1.0
        if rp[RP_INIT_Z] != 0.0:  # QuarterCar.set_state(zs, 0, 0, 0): forces at that state
            zs = rp[RP_INIT_Z]
            fy, cv = mr_current_terms(rp, coil)
            fd = mr_force(rp, vs - vu, fy, cv, z)
            ft = -kt * (zu - zr_prev)
            if ft < -fstat:
                ft = -fstat
            tr = zs - zu
            if tr < stop_lo or tr > stop_hi:
                fe = end_stop(tr, stop_c, stop_e, stop_k, stop_p)
            fs = fd + fe - kp * tr
            a_s = fs / ms
            a_u = (ft - fs) / mu
            travel = zs - zu
            in_contact = 1.0 if ft > -fstat else 0.0
        # sensor readings and due times
        s_heave = 0.0
        s_travel = 0.0
        nd_acc = nd_gyro = nd_travel = nd_load = nd_current = 0.0
        for k in range(n):
            tk = k * dt
            # SensorSuite.update
            hit, nd_acc = stream_due(tk, nd_acc, rp[RP_S_ACCEL + SF_PERIOD])
            fresh = hit
            if hit:
                s_heave, pos = measure(rp, RP_S_ACCEL, a_s, noise, pos)
            hit, nd_gyro = stream_due(tk, nd_gyro, rp[RP_S_GYRO + SF_PERIOD])
            fresh = fresh or hit
            hit, nd_travel = stream_due(tk, nd_travel, rp[RP_S_TRAVEL + SF_PERIOD])
            fresh = fresh or hit
            if hit:
                s_travel, pos = measure(rp, RP_S_TRAVEL, travel, noise, pos)
            hit, nd_load = stream_due(tk, nd_load, rp[RP_S_LOAD + SF_PERIOD])
            if hit and rp[RP_S_LOAD + SF_RMS] != 0.0:
                pos += 1  # the wheel-load reading is validation only: its number is skipped
            hit, nd_current = stream_due(tk, nd_current, rp[RP_S_CURRENT + SF_PERIOD])
            if hit and rp[RP_S_CURRENT + SF_RMS] != 0.0:
                pos += 1
            failed = corner_control(
                rp,
                cp,
                est,
                gap_coefs[r],
                kf_gains[r, 0],
                fresh,
                s_heave,
                s_travel,
                mvel,
                minv,
                mcols,
                mfcols,
                mcur,
                nv,
                ncur,
                i_max,
                res,
            )
            if failed:
                status[r] = failed
                break
            command = res[0]
            # record (the order of simulate: controller results, then the plant outputs)
            values = (
                a_s, ft, travel, rattle, in_contact, fd, coil, fe, command, res[1], res[2],
                res[3], res[4],
            )  # fmt: skip
            for ch in range(13):
                sl = slots[ch]
                if sl >= 0:
                    rec[r, sl, k, 0] = values[ch]
            if record_body:
                body[r, 0, k] = a_s
                body[r, 1, k] = 0.0
                body[r, 2, k] = 0.0
                body[r, 3, k] = vs
            if delay > 0:
                commands[k % (delay + 1)] = command
                command = commands[(k - delay) % (delay + 1)] if k >= delay else commands[0]
            if command != command:
                status[r] = 1
                break
            target = amplifier_current(command, gain, offset, amp_max)
            # QuarterCar.step: coil lag, then the Verlet sub-steps
            target = 0.0 if target < 0.0 else (coil_max if target > coil_max else target)
            coil = coil + (target - coil) * coil_g
            if coil != last_i:
                fy, cv = mr_current_terms(rp, coil)
                last_i = coil
            zr_end = road[r, k + 1, 0]
            h = dt / nsub
            hh = 0.5 * h * h
            for s in range(1, nsub + 1):
                zr = zr_end if s == nsub else zr_prev + (zr_end - zr_prev) * (s / nsub)
                zs += h * vs + hh * a_s
                zu += h * vu + hh * a_u
                # QuarterCar._accels at the predicted velocities
                fd = mr_force(rp, (vs + h * a_s) - (vu + h * a_u), fy, cv, z)
                ft = -kt * (zu - zr)
                if ft < -fstat:
                    ft = -fstat
                tr = zs - zu
                fe = 0.0
                if tr < stop_lo or tr > stop_hi:
                    fe = end_stop(tr, stop_c, stop_e, stop_k, stop_p)
                fs = fd + fe - kp * tr
                b_s = fs / ms
                b_u = (ft - fs) / mu
                vs += 0.5 * h * (a_s + b_s)
                vu += 0.5 * h * (a_u + b_u)
                a_s, a_u = b_s, b_u
            zr_prev = zr_end
            if hyst:
                z = hysteresis_advance(rp, z, vs - vu, dt)
            travel = zs - zu
            rattle = vs - vu
            in_contact = 1.0 if ft > -fstat else 0.0


# --- the full car --------------------------------------------------------------------------------


@njit(cache=True)
def full_substep(
    rp: np.ndarray,
    cps: np.ndarray,
    bs: np.ndarray,
    zu: np.ndarray,
    vu: np.ndarray,
    au: np.ndarray,
    zr: np.ndarray,
    fyc: np.ndarray,
    z: np.ndarray,
    fd: np.ndarray,
    ft: np.ndarray,
    fe: np.ndarray,
    h: float,
    long_accel: float,
    lat_accel: float,
) -> None:
    """FullCar._substep: one Verlet sub-step of ``h`` [s] with the velocity predictor for the
    damper forces; ``bs`` = (z, vz, theta, vtheta, phi, vphi, z'', theta'', phi''), ``fyc[c]``
    the damper's current terms at the coil currents (:func:`mr_current_terms`)."""
    hh = 0.5 * h * h
    h2 = 0.5 * h
    az, ath, aph = bs[6], bs[7], bs[8]
    vz, vth, vph = bs[1], bs[3], bs[5]
    zn = bs[0] + (h * vz + hh * az)
    thn = bs[2] + (h * vth + hh * ath)
    phn = bs[4] + (h * vph + hh * aph)
    pz, pth, pph = vz + h * az, vth + h * ath, vph + h * aph
    fsum = 0.0
    my = 0.0
    mx = 0.0
    for c in range(4):
        cp = cps[c]
        xk, yk = cp[CP_X], cp[CP_Y]
        v, a = vu[c], au[c]
        zuk = zu[c] + (h * v + hh * a)
        fdk = mr_force(rp, pz + yk * pph - xk * pth - (v + h * a), fyc[c, 0], fyc[c, 1], z[c])
        tr = zn + yk * phn - xk * thn - zuk
        fek = 0.0
        if tr < -cp[CP_STOP_COMP] or tr > cp[CP_STOP_EXT]:
            fek = end_stop(
                tr, cp[CP_STOP_COMP], cp[CP_STOP_EXT], cp[CP_STOP_STIFF], cp[CP_STOP_PROG]
            )
        fe[c] = fek
        fs = fdk + fek - cp[CP_KP] * tr
        ftk = cp[CP_KT] * (zr[c] - zuk)
        if ftk < -cp[CP_FSTAT]:  # lift-off: the contact cannot pull
            ftk = -cp[CP_FSTAT]
        b = (ftk - fs) * cp[CP_INV_MU]
        zu[c] = zuk
        vu[c] = v + h2 * (a + b)
        au[c] = b
        fd[c] = fdk
        ft[c] = ftk
        fsum += fs
        my -= xk * fs
        mx += yk * fs
    mh = rp[RP_MH]
    bz = fsum * rp[RP_INV_MASS]
    bth = (my - mh * long_accel) * rp[RP_INV_PITCH]
    bph = (mx + mh * lat_accel) * rp[RP_INV_ROLL]
    bs[0], bs[2], bs[4] = zn, thn, phn
    bs[1] = vz + h2 * (az + bz)
    bs[3] = vth + h2 * (ath + bth)
    bs[5] = vph + h2 * (aph + bph)
    bs[6], bs[7], bs[8] = bz, bth, bph


@njit(cache=True, inline="always")
def full_outputs(
    cps: np.ndarray,
    bs: np.ndarray,
    zu: np.ndarray,
    vu: np.ndarray,
    ft: np.ndarray,
    acc: np.ndarray,
    trv: np.ndarray,
    rat: np.ndarray,
    con: np.ndarray,
) -> None:
    """FullCar._outputs: corner accelerations, travels, rattle velocities, contact."""
    for c in range(4):
        cp = cps[c]
        x, y = cp[CP_X], cp[CP_Y]
        acc[c] = bs[6] + y * bs[8] - x * bs[7]
        trv[c] = bs[0] + y * bs[4] - x * bs[2] - zu[c]
        rat[c] = bs[1] + y * bs[5] - x * bs[3] - vu[c]
        con[c] = 1.0 if ft[c] > -cp[CP_FSTAT] else 0.0


@njit(cache=True)
def run_full(
    run_params: np.ndarray,
    corner_params: np.ndarray,
    gap_coefs: np.ndarray,
    kf_gains: np.ndarray,
    road: np.ndarray,
    accel_inputs: np.ndarray,
    noise: np.ndarray,
    map_vel: np.ndarray,
    map_inv_dv: np.ndarray,
    map_cols: np.ndarray,
    map_fcols: np.ndarray,
    map_cur: np.ndarray,
    map_sizes: np.ndarray,
    map_imax: np.ndarray,
    slots: np.ndarray,
    rec: np.ndarray,
    body: np.ndarray,
    status: np.ndarray,
) -> None:
    """Full-car runs (corners fl fr rl rr): ``road[r, k, c]``, ``accel_inputs[r, k]`` = (long,
    lat) acceleration [m/s^2] at ``k dt``; outputs as :func:`run_quarter`."""
    res = np.zeros(5)
    est = np.zeros((4, 16))
    zu = np.zeros(4)
    vu = np.zeros(4)
    au = np.zeros(4)
    zr_prev = np.zeros(4)
    zr = np.zeros(4)
    coil = np.zeros(4)
    z = np.zeros(4)
    fd = np.zeros(4)
    ft = np.zeros(4)
    fe = np.zeros(4)
    acc = np.zeros(4)
    trv = np.zeros(4)
    rat = np.zeros(4)
    con = np.zeros(4)
    s_travel = np.zeros(4)
    command = np.zeros(4)
    fyc = np.zeros((4, 2))
    last_i = np.zeros(4)
    accels = np.zeros(4)
    bs = np.zeros(9)
    record_body = body.shape[1] == 4
    for r in range(run_params.shape[0]):
        rp = run_params[r]
        cps = corner_params[r]
        n = int(rp[RP_N])
        dt = rp[RP_DT]
        nsub = int(rp[RP_SUBSTEPS])
        delay = int(rp[RP_DELAY])
        m = int(rp[RP_MAP])
        nv, ncur = map_sizes[m, 0], map_sizes[m, 1]
        mvel, minv, mcols, mcur = map_vel[m], map_inv_dv[m], map_cols[m], map_cur[m]
        mfcols = map_fcols[m]
        i_max = map_imax[m]
        amp_max = rp[RP_AMP_MAX]
        coil_g, coil_max = rp[RP_COIL_GAIN], rp[RP_COIL_MAX]
        hyst = rp[RP_D_XH] > 0.0
        max_gap = int(rp[RP_MAX_GAP])
        commands = np.zeros((delay + 1, 4))
        est[:, :] = 0.0
        est[:, 12] = rp[RP_KF_I0]  # KalmanEstimator.reset: the coil at initial_current
        pos = int(rp[RP_NOISE_START])
        # FullCar.__init__: bs = z vz theta vtheta phi vphi and the three accelerations
        bs[:] = 0.0
        zu[:] = 0.0
        vu[:] = 0.0
        au[:] = 0.0
        zr_prev[:] = 0.0
        coil[:] = 0.0
        z[:] = rp[RP_D_Z0]
        for c in range(4):
            fyc[c, 0], fyc[c, 1] = mr_current_terms(rp, 0.0)
            last_i[c] = 0.0
        fd[:] = 0.0
        ft[:] = 0.0
        fe[:] = 0.0
        acc[:] = 0.0
        trv[:] = 0.0
        rat[:] = 0.0
        con[:] = 1.0
        if rp[RP_INIT_Z] != 0.0 or rp[RP_INIT_THETA] != 0.0 or rp[RP_INIT_PHI] != 0.0:
            # FullCar.set_state: a sub-step of 0 s evaluates the forces at the state
            bs[0], bs[2], bs[4] = rp[RP_INIT_Z], rp[RP_INIT_THETA], rp[RP_INIT_PHI]
            full_substep(rp, cps, bs, zu, vu, au, zr_prev, fyc, z, fd, ft, fe, 0.0, 0.0, 0.0)
            full_outputs(cps, bs, zu, vu, ft, acc, trv, rat, con)
        # sensors and the body-rate differentiator (r1 r2 p1 p2, primed)
        s_heave = s_roll = s_pitch = 0.0
        s_travel[:] = 0.0
        nd_acc = nd_gyro = nd_travel = nd_load = nd_current = 0.0
        r1 = r2 = p1 = p2 = 0.0
        roll_accel = pitch_accel = 0.0
        since_r = 0
        rates_primed = False
        for k in range(n):
            tk = k * dt
            # SensorSuite.update
            hit, nd_acc = stream_due(tk, nd_acc, rp[RP_S_ACCEL + SF_PERIOD])
            fresh = hit
            if hit:
                s_heave, pos = measure(rp, RP_S_ACCEL, bs[6], noise, pos)
            hit, nd_gyro = stream_due(tk, nd_gyro, rp[RP_S_GYRO + SF_PERIOD])
            fresh = fresh or hit
            if hit:
                s_roll, pos = measure(rp, RP_S_GYRO, bs[5], noise, pos)
                s_pitch, pos = measure(rp, RP_S_GYRO, bs[3], noise, pos)
            hit, nd_travel = stream_due(tk, nd_travel, rp[RP_S_TRAVEL + SF_PERIOD])
            fresh = fresh or hit
            if hit:
                for c in range(4):
                    s_travel[c], pos = measure(rp, RP_S_TRAVEL, trv[c], noise, pos)
            hit, nd_load = stream_due(tk, nd_load, rp[RP_S_LOAD + SF_PERIOD])
            if hit and rp[RP_S_LOAD + SF_RMS] != 0.0:
                pos += 4
            hit, nd_current = stream_due(tk, nd_current, rp[RP_S_CURRENT + SF_PERIOD])
            if hit and rp[RP_S_CURRENT + SF_RMS] != 0.0:
                pos += 4
            # VehicleController.step: BodyRateDifferentiator, Eq 5.1, four pipelines
            if max_gap > 0 and not fresh and rates_primed:
                since_r += 1  # no new sample: the last angular accelerations are held
            else:
                gap = since_r + 1
                if max_gap > 0 and gap > max_gap:
                    gap = max_gap
                since_r = 0
                co = gap_coefs[r, gap - 1]
                a1, a2, g1 = co[0], co[1], co[3]
                if not rates_primed:
                    r1 = s_roll / (1.0 + a1 + a2)
                    r2 = r1
                    p1 = s_pitch / (1.0 + a1 + a2)
                    p2 = p1
                    rates_primed = True
                wr = s_roll - a1 * r1 - a2 * r2
                wp = s_pitch - a1 * p1 - a2 * p2
                roll_accel = g1 * (wr - r2)
                pitch_accel = g1 * (wp - p2)
                r2 = r1
                r1 = wr
                p2 = p1
                p1 = wp
            lost = 0
            for c in range(4):
                cp = cps[c]
                accels[c] = s_heave + cp[CP_CTL_Y] * roll_accel - cp[CP_CTL_X] * pitch_accel
            for c in range(4):
                failed = corner_control(
                    rp,
                    cps[c],
                    est[c],
                    gap_coefs[r],
                    kf_gains[r, c],
                    fresh,
                    accels[c],
                    s_travel[c],
                    mvel,
                    minv,
                    mcols,
                    mfcols,
                    mcur,
                    nv,
                    ncur,
                    i_max,
                    res,
                )
                if failed:
                    lost = failed
                command[c] = res[0]
                values = (
                    acc[c],
                    ft[c],
                    trv[c],
                    rat[c],
                    con[c],
                    fd[c],
                    coil[c],
                    fe[c],
                    res[0],
                    res[1],
                    res[2],
                    res[3],
                    res[4],
                )
                for ch in range(13):
                    sl = slots[ch]
                    if sl >= 0:
                        rec[r, sl, k, c] = values[ch]
            if lost:
                status[r] = lost
                break
            if record_body:
                body[r, 0, k] = bs[6]
                body[r, 1, k] = bs[5]
                body[r, 2, k] = bs[3]
                body[r, 3, k] = bs[1]
            if delay > 0:
                commands[k % (delay + 1), :] = command
                src = (k - delay) % (delay + 1) if k >= delay else 0
                for c in range(4):
                    command[c] = commands[src, c]
            bad = False
            for c in range(4):
                if command[c] != command[c]:
                    bad = True
                cp = cps[c]
                target = amplifier_current(command[c], cp[CP_AMP_GAIN], cp[CP_AMP_OFFSET], amp_max)
                # CoilLag.advance
                target = 0.0 if target < 0.0 else (coil_max if target > coil_max else target)
                coil[c] = coil[c] + (target - coil[c]) * coil_g
                if coil[c] != last_i[c]:
                    fyc[c, 0], fyc[c, 1] = mr_current_terms(rp, coil[c])
                    last_i[c] = coil[c]
            if bad:
                status[r] = 1
                break
            long_accel = accel_inputs[r, k + 1, 0]
            lat_accel = accel_inputs[r, k + 1, 1]
            h = dt / nsub
            for s in range(1, nsub + 1):
                for c in range(4):
                    zr_end = road[r, k + 1, c]
                    if s == nsub:
                        zr[c] = zr_end
                    else:
                        zr[c] = zr_prev[c] + (zr_end - zr_prev[c]) * (s / nsub)
                full_substep(
                    rp, cps, bs, zu, vu, au, zr, fyc, z, fd, ft, fe, h, long_accel, lat_accel
                )
            for c in range(4):
                zr_prev[c] = road[r, k + 1, c]
            # FullCar._outputs, then the dampers' states
            full_outputs(cps, bs, zu, vu, ft, acc, trv, rat, con)
            if hyst:
                for c in range(4):
                    z[c] = hysteresis_advance(rp, z[c], rat[c], dt)
