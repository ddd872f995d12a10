# A foreign node floods the bus with 10 kHz of frames (id 0x7E0, not in the DBC) for 0.5 s.
# Expected: every one rejected as unknown_id and counted; in lockstep no cycle is missed.
name: fault-flood
description: 10 kHz of foreign frames (0x7E0) for 0.5 s at t = 0.3 s
vehicle: full
speed: 10.0
duration: 1.0
seed: 15
road:
  segments:
    - {kind: iso8608, class: B, duration: 1.0}
faults:
  - {kind: flood, at: 0.3, duration: 0.5, rate_hz: 10000, can_id: 0x7E0}
