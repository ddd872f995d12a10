# kerb step down 8 cm at 12 m/s, at t = 1 s, both tracks; half-cosine ramp 0.215 m = sqrt(2 R h - h^2), the rise of the centre of a 0.33 m wheel
name: kerb-down-0.08-12
description: "kerb step down 8 cm at 12 m/s, at t = 1 s, both tracks; half-cosine ramp 0.215 m = sqrt(2 R h - h^2), the rise of the centre of a 0.33 m wheel"
vehicle: quarter
speed: 12            # m/s
duration: 4.01792          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: step, height: -0.08, ramp: 0.215, at: 12, length: 48.215}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: kerb-down, speed: 12, size: "0.08"}}
