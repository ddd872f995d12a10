# kerb step up 10 cm (half-cosine ramp 0.15 m) at 5 m/s, at t = 1 s, both tracks
name: kerb-up-0.10-5
description: "kerb step up 10 cm (half-cosine ramp 0.15 m) at 5 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 5            # m/s
duration: 4.03          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: step, height: 0.1, ramp: 0.15, at: 5, length: 20.15}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: kerb-up, speed: 5, size: "0.10"}}
