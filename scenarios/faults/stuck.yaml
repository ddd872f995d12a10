# A stuck travel sensor at the front-left corner (its value frozen, counter and CRC still
# good: only the daemon's plausibility check can see it). Expected: corner fl DEGRADED (fixed
# failsafe current) while the other corners stay controlled, then controlled again.
name: fault-stuck
description: front-left travel value stuck for 200 ms at t = 0.5 s
vehicle: full
speed: 10.0
duration: 1.2
seed: 12
road:
  segments:
    - {kind: iso8608, class: B, duration: 1.2}
faults:
  - {kind: stuck, target: travel, corner: fl, at: 0.5, duration: 0.2}
