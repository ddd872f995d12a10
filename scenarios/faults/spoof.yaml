# An attacker node (issue 14.14) sends, every period for 0.2 s, a forged IMU frame just before the
# real one: the counter the real frame will carry, a correct CRC, 49 m/s^2 heave. Expected: the bus
# alarm (two senders of IMU, implausible heave) within a few periods, FAILSAFE while it lasts and
# for the 1 s hold after, then ACTIVE again.
name: fault-spoof
description: an attacker node forges one IMU frame per period (good CRC, next counter, 49 m/s^2) for 0.2 s at t = 0.4 s
vehicle: full
speed: 10.0
duration: 1.8
seed: 19
road:
  segments:
    - {kind: iso8608, class: B, duration: 1.8}
faults:
  - {kind: spoof, target: imu, at: 0.4, duration: 0.2, heave_accel: 49.0}
