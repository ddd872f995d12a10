# kerb step up 8 cm at 6 m/s, at t = 1 s, both tracks; half-cosine ramp 0.215 m = sqrt(2 R h - h^2), the rise of the centre of a 0.33 m wheel
name: kerb-up-0.08-6
description: "kerb step up 8 cm at 6 m/s, at t = 1 s, both tracks; half-cosine ramp 0.215 m = sqrt(2 R h - h^2), the rise of the centre of a 0.33 m wheel"
vehicle: quarter
speed: 6            # m/s
duration: 4.03583          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: step, height: 0.08, ramp: 0.215, at: 6, length: 24.215}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: kerb-up, speed: 6, size: "0.08"}}
