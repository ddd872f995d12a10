# The amplifier reports overtemperature (all channels off) for 100 ms.
# Expected: FAILSAFE while the fault bit is reported, ACTIVE again afterwards.
name: fault-amplifier
description: amplifier overtemperature fault bit for 100 ms at t = 0.5 s
vehicle: full
speed: 10.0
duration: 1.0
seed: 14
road:
  segments:
    - {kind: iso8608, class: B, duration: 1.0}
faults:
  - {kind: amplifier_fault, fault: overtemp, at: 0.5, duration: 0.1}
