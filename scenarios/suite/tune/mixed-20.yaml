# a 62 s mixed drive at 12, 20, 28 m/s: ISO classes A-C, bumps and potholes, speed changes that pitch the body
name: mixed-20
description: "a 62 s mixed drive at 12, 20, 28 m/s: ISO classes A-C, bumps and potholes, speed changes that pitch the body"
vehicle: quarter
speed: 20            # m/s
duration: 62          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: iso8608, class: B, length: 250}
    - {kind: bump, height: 0.04, bump_length: 1.0, at: 10, length: 30}
    - {kind: iso8608, class: C, length: 250}
    - {kind: bump, height: -0.05, bump_length: 0.8, at: 10, length: 30}
    - {kind: iso8608, class: A, length: 450}
    - {kind: iso8608, class: B, length: 100}
    - {kind: bump, height: 0.08, bump_length: 2.0, at: 10, length: 30}
    - {kind: iso8608, class: B, length: 40}
manoeuvres:
  - {axis: longitudinal, shape: constant, amplitude: 1.6, start: 15, end: 20}
  - {axis: longitudinal, shape: constant, amplitude: 1.6, start: 35, end: 40}
  - {axis: longitudinal, shape: constant, amplitude: -3.2, start: 50, end: 55}
speed_profile:
  - {t: 0, speed: 12}
  - {t: 15, speed: 12}
  - {t: 20, speed: 20}
  - {t: 35, speed: 20}
  - {t: 40, speed: 28}
  - {t: 50, speed: 28}
  - {t: 55, speed: 12}
  - {t: 62, speed: 12}
metrics: {start: 1}
suite: {family: mixed, vehicles: [quarter, full], case: {kind: mixed, speed: 20, size: null}}
