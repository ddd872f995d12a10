# Cadillac STS, thesis Table 4.1 (the shipped config/sts.yaml car),
# unladen: sprung mass 0.8 x nominal (issue 20 item 2).
# Nominal corner: thesis Table 4.1 (ms 493 kg, mu 62 kg, kp 35.6 kN/m, kt 277 kN/m); body
# 1.27 Hz, wheel hop 11.3 Hz. Geometry and inertias as config/sts.yaml.
# Unladen: every corner's sprung mass 0.8 x 493 kg = 394.4 kg (load spread like the
# body, so the roll/pitch inertias scale by 0.8 too); springs, tyres, CoG height unchanged.
# This load: body 1.42 Hz, wheel hop 11.3 Hz. Same damper map, controller and amplifier
# as config/sts.yaml. Coordinates (ISO 8855): x forward, y left, from the CoG [m]; equal
# corner masses put the CoG midway between the axles.
vehicle:
  name: cadillac-sts-table-4.1-unladen
  corners:
    fl: {sprung_mass: 394.4, unsprung_mass: 62, spring_stiffness: 35600, tire_stiffness: 277000, x: 1.478, y: 0.79}
    fr: {sprung_mass: 394.4, unsprung_mass: 62, spring_stiffness: 35600, tire_stiffness: 277000, x: 1.478, y: -0.79}
    rl: {sprung_mass: 394.4, unsprung_mass: 62, spring_stiffness: 35600, tire_stiffness: 277000, x: -1.478, y: 0.79}
    rr: {sprung_mass: 394.4, unsprung_mass: 62, spring_stiffness: 35600, tire_stiffness: 277000, x: -1.478, y: -0.79}
  body:
    roll_inertia: 680       # kg m^2
    pitch_inertia: 2880     # kg m^2
    cog_height: 0.55        # m
  damper_map: builtin:default

controller:
  kind: adaptive
  rate_hz: 1000
  trigger: timer
  passive_current: 2.0      # A, the thesis's "passive" run (section 5.4)
  sky_damping: 2500         # N s/m, Eq 2.29
  ground_damping: 4000      # N s/m, Eq 2.31 (~0.45 of the wheel critical damping)
  onoff_min_damping: 300    # N s/m, Eq 2.30/2.33
  onoff_max_damping: 4000
  linear_damping: 2500      # N s/m, kind linear: F = -c v through the inverse map
  coil_compensation: none   # none | inverse (exact inverse of the coil lag, docs/control.md)
  estimator:
    kind: fig45             # fig45 (section 4.3 filters) | kalman (docs/control.md)
    highpass_hz: 0.5        # before the integrator (section 4.3)
    lowpass_hz: 30.0        # before the differentiators
  adaptive:                 # section 4.4.1
    fast_threshold: 0.8
    fast_full: 1.0
    tau_f: 0.05
    rms_window: 0.5         # s (docs/control.md: faster detection of a rougher road)
    slow_target: 0.1666667
    slow_gain: 5.0
    handling_lead: 0.04     # s, zu'' prediction of the handling term (docs/control.md)
    velocity_lead: 0.04     # s, rattle velocity prediction for the inverse map
    loop: literal           # literal Eq 4.10 | solved (algebraic loop solved, docs/control.md)

amplifier:
  max_current: 4.2
  command_timeout: 0.02
  fallback_duty: 0.476      # 2.0 A at gain 4.2 A per unit duty
  coil_time_constant: 0.010

safety:
  failsafe_current: 2.0
  stale_cycles: 3
  valid_after: 3
  invalid_after: 3
  counter_max_step: 3
  # Degradation (docs/daemon.md, "Degradation"). IMU and TRAVEL come every 1 ms,
  # AMPLIFIER_STATUS every 10 ms (DBC cycle times); figures below for those.
  hold_periods: 5          # newest valid IMU/TRAVEL sample used for up to 5 periods (5 ms);
                           # older, control pauses and the currents ramp to failsafe
  timeout_periods: 10      # lost after 10 periods without a valid frame (10 ms; amplifier
                           # status 100 ms) -> FAILSAFE; opendbc uses ~10; >= hold_periods
  recover_cycles: 10       # a lost signal or a fault is over after 10 valid cycles in a row
  current_ramp_rate: 100.0 # A/s between failsafe and controlled currents: 2 A <-> 0 or 4.2 A
                           # in <= 22 ms, instead of a step
  estimator_warmup: 0.025  # s the restarted estimator settles before it drives the currents
                           # (3 time constants of its 30 Hz low-pass, 1/(zeta*omega) = 7.5 ms)

bus:
  interface: socketcan
  channel: can0
  bitrate: 1000000
  fd: false                 # true for security.authenticate (SecOC PDUs are CAN FD frames)

# SecOC authentication on CAN FD (docs/security.md): the listed messages are sent and accepted
# only as their secured variant (freshness + truncated AES-CMAC). The key is never here:
# security.key_file (16 raw bytes or 32 hex digits, chmod 600) or systemd's
# LoadCredential=<key_credential>:PATH ($CREDENTIALS_DIRECTORY/<key_credential>).
security:
  authenticate: []          # e.g. [IMU, DAMPER_COMMAND]; needs bus.fd: true
  key_credential: semiactive-secoc-key
  freshness_file: ""        # kept across restarts; "" = $STATE_DIRECTORY/secoc-freshness.json

logging:
  directory: /var/log/semiactive
  rotate_bytes: 268435456
  rotate_seconds: 3600
  queue_size: 100000
  # Retention (docs/daemon.md, "Files on the vehicle"): a 1 kHz run logs ~2 GB per hour of
  # driving. At start and at each rotation the oldest closed semiactive-*.mcap files in the
  # directory are deleted until all of them together fit retention_max_bytes (the open files
  # count, they are never deleted) and none is older than retention_max_age_seconds; files of
  # other names are never touched. null = no limit. Size it to the disk: 32 GiB ~ 16 h. On a
  # log partition of its own also set retention_min_free_bytes (e.g. 2147483648: 2 GiB, ~1 h
  # of driving, kept free whatever else fills it); off here (a RAM-backed test root would lose
  # every closed log at each start).
  retention_max_bytes: 34359738368     # 32 GiB; at least rotate_bytes
  retention_max_age_seconds: 2592000   # 30 days
  retention_min_free_bytes: null

realtime:
  sched_fifo_priority: 40   # systemd unit: LimitRTPRIO=40, CPUSchedulingPriority=40
  gc_freeze: true
  lock_memory: true

dbc: builtin:semiactive
