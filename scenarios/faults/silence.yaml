# The vehicle node goes silent (no sensor, status or SYNC frames) for 40 ms.
# Expected: the daemon sees every message stale (FAILSAFE); without commands the amplifier
# falls back to its fallback duty after amplifier.command_timeout; all recovers afterwards.
name: fault-silence
description: the vehicle node sends nothing for 40 ms at t = 0.5 s
vehicle: full
speed: 10.0
duration: 1.0
seed: 16
road:
  segments:
    - {kind: iso8608, class: B, duration: 1.0}
faults:
  - {kind: bus_silence, at: 0.5, duration: 0.04}
