# kerb step up 10 cm at 5 m/s, at t = 1 s, both tracks; half-cosine ramp 0.237 m = sqrt(2 R h - h^2), the rise of the centre of a 0.33 m wheel
name: kerb-up-0.10-5
description: "kerb step up 10 cm at 5 m/s, at t = 1 s, both tracks; half-cosine ramp 0.237 m = sqrt(2 R h - h^2), the rise of the centre of a 0.33 m wheel"
vehicle: quarter
speed: 5            # m/s
duration: 4.0474          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: step, height: 0.1, ramp: 0.237, at: 5, length: 20.237}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: kerb-up, speed: 5, size: "0.10"}}
