# Sensor dropout: the IMU frames stop for 50 ms, later the TRAVEL frames for 30 ms.
# Expected: FAILSAFE within 3 cycles of each (a message is stale after safety.stale_cycles of
# its cycle times), commands keep flowing (at the failsafe current), recovery to ACTIVE after
# safety.valid_after good frames.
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
