# Every fault kind once, spaced out, in one short run: the vcan tier of the HIL suite uses it
# (each process start costs tens of seconds in the emulated guest). See the single-fault files
# next to it for what each one must show.
name: fault-combined
description: dropout, stuck, CRC, counter, amplifier fault, flood and silence in 1.3 s
vehicle: full
speed: 10.0
duration: 1.3
seed: 17
road:
  segments:
    - {kind: iso8608, class: B, duration: 1.3}
faults:
  - {kind: dropout, target: imu, at: 0.15, duration: 0.03}
  - {kind: bad_crc, target: travel, at: 0.3, duration: 0.0015}
  - {kind: frozen_counter, target: imu, at: 0.4, duration: 0.0015}
  - {kind: amplifier_fault, fault: overtemp, at: 0.5, duration: 0.05}
  - {kind: stuck, target: travel, corner: rr, at: 0.7, duration: 0.15}
  - {kind: flood, at: 0.95, duration: 0.1, rate_hz: 10000, can_id: 0x7E0}
  - {kind: bus_silence, at: 1.15, duration: 0.04}
