"""Array layout shared by the batched kernel (:mod:`.batch_kernel`) and its front end.

The kernel takes every run's numbers as rows of two float arrays: ``run_params[r, RP_*]``
(scalars of run ``r``) and ``corner_params[r, c, CP_*]`` (corner ``c`` of run ``r``). This module
holds only the column indices and the controller ids, so the front end can build the arrays
without importing numba. A new controller is a new id here, its parameters in ``RP_CTL_P0..``,
and a branch in ``batch_kernel.force_law`` (or ``current_law``).
"""

from __future__ import annotations

# --- controller ids (CTL_*) and which ones are force laws -----------------------------------
CTL_CURRENT = 0
"""``passive`` / ``constant_current``: the current ``P0`` [A]."""
CTL_LINEAR = 1
"""``linear``: ``P0`` = damping [N s/m]."""
CTL_SKYHOOK = 2
"""``skyhook``: ``P0`` = d_sky [N s/m]."""
CTL_SKYHOOK_ADD = 3
"""``skyhook_add``: ``P0`` = crossover [rad/s], ``P1`` = d_min, ``P2`` = d_max [N s/m]."""
CTL_GROUNDHOOK = 4
"""``groundhook``: ``P0`` = d_gnd [N s/m]."""
CTL_SKYHOOK_ONOFF = 5
"""``skyhook_onoff``: ``P1`` = d_min, ``P2`` = d_max [N s/m]."""
CTL_RAKHEJA_SANKAR = 6
"""``rakheja_sankar``: the controller corner's spring stiffness (``CP_CTL_KP``)."""
CTL_RAKHEJA_SANKAR_ONOFF = 7
"""``rakheja_sankar_onoff``: ``P1`` = d_min, ``P2`` = d_max [N s/m]."""
CTL_SKYHOOK_GROUNDHOOK = 8
"""``skyhook_groundhook``: ``P0`` = weight, ``P1`` = d_sky, ``P2`` = d_gnd."""
CTL_CLIPPED_OPTIMAL = 9
"""``clipped_optimal`` without preview on the Kalman estimator: ``RP_CO_*``, ``RP_KF_*``,
``CP_KF_*``, ``CP_CO_*`` and the kernel's ``kf_gains`` (the correction gain per sample gap)."""

CONTROLLER_IDS: dict[str, int] = {
    "passive": CTL_CURRENT,
    "constant_current": CTL_CURRENT,
    "linear": CTL_LINEAR,
    "skyhook": CTL_SKYHOOK,
    "skyhook_add": CTL_SKYHOOK_ADD,
    "groundhook": CTL_GROUNDHOOK,
    "skyhook_onoff": CTL_SKYHOOK_ONOFF,
    "rakheja_sankar": CTL_RAKHEJA_SANKAR,
    "rakheja_sankar_onoff": CTL_RAKHEJA_SANKAR_ONOFF,
    "skyhook_groundhook": CTL_SKYHOOK_GROUNDHOOK,
    "clipped_optimal": CTL_CLIPPED_OPTIMAL,
}
"""Controller kinds (``ControllerConfig.kind``) the kernel implements."""

# --- run_params columns ------------------------------------------------------------------------
RP_DT = 0  # control period [s]
RP_SUBSTEPS = 1  # plant sub-steps per period
RP_DELAY = 2  # actuation delay [control periods]
RP_N = 3  # control cycles of the run
RP_COIL_GAIN = 4  # plant coil lag 1 - exp(-dt/tau) (1 if tau = 0)
RP_COIL_MAX = 5  # plant coil clip [A]
RP_AMP_MAX = 6  # amplifier max_current [A]
# true damper (MRDamperCharacteristic / HystereticMRDamper, x ScaledDamper)
RP_D_FY0 = 7
RP_D_FYS = 8
RP_D_ISAT = 9
RP_D_POW = 10
RP_D_NORM = 11
RP_D_C0 = 12
RP_D_CS = 13
RP_D_V0 = 14
RP_D_COMP = 15
RP_D_XH = 16  # hysteresis displacement [m]; 0 = no hysteresis
RP_D_SCALE = 17  # true force / the model's (map_scale perturbation)
RP_D_Z0 = 18  # initial hysteresis state
# sensor streams: base + SF_* (period [s], noise rms, bias, resolution, 1/resolution or 0)
RP_S_ACCEL = 19
RP_S_GYRO = 24
RP_S_TRAVEL = 29
RP_S_LOAD = 34
RP_S_CURRENT = 39
SF_PERIOD = 0
SF_RMS = 1
SF_BIAS = 2
SF_RES = 3
SF_INV_RES = 4
# Fig 4.5 estimator: LowpassDerivatives a1 a2 g0 g1 g2, HP/s biquad b0 b1 b2 a1 a2
RP_E_A1 = 44
RP_E_A2 = 45
RP_E_G0 = 46
RP_E_G1 = 47
RP_E_G2 = 48
RP_E_B0 = 49
RP_E_B1 = 50
RP_E_B2 = 51
RP_E_C1 = 52
RP_E_C2 = 53
RP_COMP_GAIN = 54  # pipeline coil inverse gain (coil_compensation 'inverse'); 0 = none
RP_MAP = 55  # index of the controller's damper map in the stacked maps
RP_INV_MASS = 56  # full car: 1 / sum of sprung masses
RP_INV_PITCH = 57
RP_INV_ROLL = 58
RP_MH = 59  # mass * cog height [kg m]
RP_CTL = 60  # controller id
RP_CTL_P0 = 61
RP_CTL_P1 = 62
RP_CTL_P2 = 63
RP_CTL_P3 = 64
RP_NOISE_START = 65  # first standard-normal number of the run in the flat noise array
RP_INIT_Z = 66  # initial displacement (kernel only): body heave (quarter: zs) [m] ...
RP_INIT_THETA = 67  # ... pitch [rad] (full car) ...
RP_INIT_PHI = 68  # ... roll [rad] (full car); wheels at rest, the plant's set_state
RP_MAX_GAP = 69  # 0: the estimator updates every cycle; > 0: it holds its estimate on cycles
# without a fresh IMU/travel sample and runs the filters of the actual interval (at most
# this many cycles) on the next one (CornerEstimator.update(..., fresh))
# clipped_optimal (ClippedOptimal) and its KalmanEstimator
RP_CO_EMA = 70  # roughness running-mean gain -expm1(-dt / roughness_window)
RP_CO_LAG = 71  # 1: the force state Fd is fed back (model_coil_lag and tau > 0)
RP_CO_NPTS = 72  # number of scheduled gains (roughness points)
RP_CO_PT0 = 73  # roughness points, CO_MAX_POINTS of them
CO_MAX_POINTS = 8  # ClippedOptimalConfig.roughness max_length
RP_KF_COIL_GAIN = RP_CO_PT0 + CO_MAX_POINTS  # estimator's coil lag 1 - exp(-dt/tau) (1: tau 0)
RP_KF_I0 = RP_KF_COIL_GAIN + 1  # estimator's initial_current [A]
RP_KF_NGAP = RP_KF_I0 + 1  # correction gains packed (sample gaps 1..this many cycles)
RP_SIZE = RP_KF_NGAP + 1

KF_MAX_GAP = 50  # kalman.MAX_GAP: longer gaps use this gap's gain
KF_GAIN = 10  # entries of one Kalman correction gain (5 states x 2 measurements, row-major)

# the filter coefficients of one sample interval (rows of the kernel's ``gap_coefs[r, gap - 1]``):
# LowpassDerivatives a1 a2 g0 g1 g2, then the HP/s biquad b0 b1 b2 a1 a2
GAP_COEFS = 10

# --- corner_params columns ---------------------------------------------------------------------
CP_X = 0  # plant corner x from the CoG [m]
CP_Y = 1
CP_MS = 2  # plant sprung mass [kg]
CP_MU = 3
CP_KP = 4
CP_KT = 5
CP_FSTAT = 6  # static tire force [N] (> 0)
CP_INV_MU = 7
CP_STOP_COMP = 8
CP_STOP_EXT = 9
CP_STOP_STIFF = 10
CP_STOP_PROG = 11
CP_AMP_GAIN = 12  # amplifier channel gain [A per unit duty]
CP_AMP_OFFSET = 13
CP_CTL_MS = 14  # the controller's corner model (estimator Ftire)
CP_CTL_MU = 15
CP_CTL_X = 16  # the controller's corner position (Eq 5.1)
CP_CTL_Y = 17
CP_CTL_KP = 18
CP_CTL_KT = 19  # the controller corner's tire stiffness (Kalman model)
CP_CO_INV_FSTAT2 = 20  # ClippedOptimal: 1 / Fstat^2 of the controller's corner [1/N^2]
CP_KF_A = 21  # KalmanEstimator A, rows 0..3 (20 numbers, row-major; row 4 is the random walk)
CP_KF_B = CP_KF_A + 20  # B[0..3]
CP_CO_GAINS = CP_KF_B + 4  # ClippedOptimal._gains: CO_MAX_POINTS x 5 state gains
CP_SIZE = CP_CO_GAINS + 5 * CO_MAX_POINTS

# --- recorded corner channels: simulate.CORNER_CHANNELS[:10], the tire estimate, alpha, alpha_s -
CH_SPRUNG_ACCEL = 0
CH_TIRE_FORCE = 1
CH_TRAVEL = 2
CH_RATTLE_VELOCITY = 3
CH_IN_CONTACT = 4
CH_DAMPER_FORCE = 5
CH_COIL_CURRENT = 6
CH_END_STOP_FORCE = 7
CH_CURRENT_COMMAND = 8
CH_FORCE_DEMAND = 9
CH_TIRE_FORCE_ESTIMATE = 10
CH_ALPHA = 11  # CornerResult.alpha (clipped_optimal: the gain blend; else 0)
CH_ALPHA_S = 12  # CornerResult.alpha_s (clipped_optimal: the roughness; else 0)
N_KERNEL_CHANNELS = 13
BODY_RECORDED: tuple[str, ...] = ("heave_accel", "roll_rate", "pitch_rate", "heave_velocity")
"""Rows of the kernel's body record; ``heave_velocity`` (body z' [m/s], a quarter car's zs')
is the kernel's own (energy checks), the others are simulate.BODY_CHANNELS'."""
KERNEL_CHANNELS: tuple[str, ...] = (
    "sprung_accel",
    "tire_force",
    "travel",
    "rattle_velocity",
    "in_contact",
    "damper_force",
    "coil_current",
    "end_stop_force",
    "current_command",
    "force_demand",
    "tire_force_estimate",
    "alpha",
    "alpha_s",
)
