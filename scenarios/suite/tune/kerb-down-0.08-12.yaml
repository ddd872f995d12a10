# kerb step down 8 cm (half-cosine ramp 0.15 m) at 12 m/s, at t = 1 s, both tracks
name: kerb-down-0.08-12
description: "kerb step down 8 cm (half-cosine ramp 0.15 m) at 12 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 12            # m/s
duration: 4.0125          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: step, height: -0.08, ramp: 0.15, at: 12, length: 48.15}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: kerb-down, speed: 12, size: "0.08"}}
