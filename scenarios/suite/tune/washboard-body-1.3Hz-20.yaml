# washboard near the body frequency: 20 mm amplitude at 1.3 Hz (wavelength 15.4 m at 20 m/s) for 4 s
name: washboard-body-1.3Hz-20
description: "washboard near the body frequency: 20 mm amplitude at 1.3 Hz (wavelength 15.4 m at 20 m/s) for 4 s"
vehicle: quarter
speed: 20            # m/s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: flat, length: 20}
    - {kind: sine, amplitude: 0.02, frequency: 1.3, duration: 4}
    - {kind: flat, duration: 3}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: washboard-body, speed: 20, size: "1.3Hz/0.020"}}
