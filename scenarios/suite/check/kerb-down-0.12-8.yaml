# kerb step down 12 cm at 8 m/s, at t = 1 s, both tracks; half-cosine ramp 0.255 m = sqrt(2 R h - h^2), the rise of the centre of a 0.33 m wheel
name: kerb-down-0.12-8
description: "kerb step down 12 cm at 8 m/s, at t = 1 s, both tracks; half-cosine ramp 0.255 m = sqrt(2 R h - h^2), the rise of the centre of a 0.33 m wheel"
vehicle: quarter
speed: 8            # m/s
duration: 4.03188          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: step, height: -0.12, ramp: 0.255, at: 8, length: 32.255}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: kerb-down, speed: 8, size: "0.12"}}
