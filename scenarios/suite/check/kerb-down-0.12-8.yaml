# kerb step down 12 cm (half-cosine ramp 0.15 m) at 8 m/s, at t = 1 s, both tracks
name: kerb-down-0.12-8
description: "kerb step down 12 cm (half-cosine ramp 0.15 m) at 8 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 8            # m/s
duration: 4.01875          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: step, height: -0.12, ramp: 0.15, at: 8, length: 32.15}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: kerb-down, speed: 8, size: "0.12"}}
