# kerb step up 8 cm (half-cosine ramp 0.15 m) at 6 m/s, at t = 1 s, both tracks
name: kerb-up-0.08-6
description: "kerb step up 8 cm (half-cosine ramp 0.15 m) at 6 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 6            # m/s
duration: 4.025          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: step, height: 0.08, ramp: 0.15, at: 6, length: 24.15}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: kerb-up, speed: 6, size: "0.08"}}
