# Bus-level corruption: frames with a wrong CRC, then frames repeating their rolling counter.
# Short bursts (2 frames, 1.5 ms) stay below safety.invalid_after (3): rejected and counted, no mode
# change. Long bursts (20 ms) make the message invalid once: one FAILSAFE, one recovery,
# no flapping.
name: fault-crc-counter
description: wrong CRC and frozen counter bursts on IMU and TRAVEL
vehicle: full
speed: 10.0
duration: 1.4
seed: 13
road:
  segments:
    - {kind: iso8608, class: B, duration: 1.4}
faults:
  - {kind: bad_crc, target: imu, at: 0.3, duration: 0.0015}
  - {kind: frozen_counter, target: travel, at: 0.5, duration: 0.0015}
  - {kind: bad_crc, target: travel, at: 0.7, duration: 0.02}
  - {kind: frozen_counter, target: imu, at: 1.0, duration: 0.02}
