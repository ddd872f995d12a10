# Sensor dropout: the IMU frames stop for 50 ms, later the TRAVEL frames for 30 ms.
# Expected: held for safety.hold_periods, FAILSAFE after safety.timeout_periods (10 periods:
# the 11th cycle) of each, commands keep flowing (ramping to the failsafe current), recovery
# to ACTIVE after safety.valid_after good frames and safety.recover_cycles valid cycles.
name: fault-dropout
description: IMU frames missing 50 ms at t = 0.5 s, TRAVEL frames missing 30 ms at t = 1.0 s
vehicle: full
speed: 10.0
duration: 1.5
seed: 11
road:
  segments:
    - {kind: iso8608, class: B, duration: 1.5}
faults:
  - {kind: dropout, target: imu, at: 0.5, duration: 0.05}
  - {kind: dropout, target: travel, at: 1.0, duration: 0.03}
