# washboard near the body frequency: 25 mm amplitude at 1.1 Hz (wavelength 13.6 m at 15 m/s) for 4 s
name: washboard-body-1.1Hz-15
description: "washboard near the body frequency: 25 mm amplitude at 1.1 Hz (wavelength 13.6 m at 15 m/s) for 4 s"
vehicle: quarter
speed: 15            # m/s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: flat, length: 15}
    - {kind: sine, amplitude: 0.025, frequency: 1.1, duration: 4}
    - {kind: flat, duration: 3}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: washboard-body, speed: 15, size: "1.1Hz/0.025"}}
