# washboard near the wheel frequency: 4 mm amplitude at 11 Hz (wavelength 0.909 m at 10 m/s) for 4 s
name: washboard-wheel-11Hz-10
description: "washboard near the wheel frequency: 4 mm amplitude at 11 Hz (wavelength 0.909 m at 10 m/s) for 4 s"
vehicle: quarter
speed: 10            # m/s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: flat, length: 10}
    - {kind: sine, amplitude: 0.004, frequency: 11, duration: 4}
    - {kind: flat, duration: 3}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: washboard-wheel, speed: 10, size: "11Hz/0.004"}}
