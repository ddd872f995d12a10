# washboard near the wheel frequency: 5 mm amplitude at 10 Hz (wavelength 1.2 m at 12 m/s) for 4 s
name: washboard-wheel-10Hz-12
description: "washboard near the wheel frequency: 5 mm amplitude at 10 Hz (wavelength 1.2 m at 12 m/s) for 4 s"
vehicle: quarter
speed: 12            # m/s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: flat, length: 12}
    - {kind: sine, amplitude: 0.005, frequency: 10, duration: 4}
    - {kind: flat, duration: 3}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: washboard-wheel, speed: 12, size: "10Hz/0.005"}}
