# a 60 s mixed drive at 10, 15, 25, 35 m/s: ISO classes A-C, bumps and potholes, speed changes that pitch the body
name: mixed-15
description: "a 60 s mixed drive at 10, 15, 25, 35 m/s: ISO classes A-C, bumps and potholes, speed changes that pitch the body"
vehicle: quarter
speed: 15            # m/s
duration: 60          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: iso8608, class: B, length: 280}
    - {kind: bump, height: 0.03, bump_length: 0.8, at: 10, length: 30}
    - {kind: iso8608, class: C, length: 300}
    - {kind: bump, height: -0.025, bump_length: 0.4, at: 10, length: 30}
    - {kind: iso8608, class: A, length: 450}
    - {kind: iso8608, class: B, length: 200}
    - {kind: bump, height: -0.04, bump_length: 0.6, at: 10, length: 30}
    - {kind: iso8608, class: C, length: 60}
manoeuvres:
  - {axis: longitudinal, shape: constant, amplitude: 2, start: 12, end: 17}
  - {axis: longitudinal, shape: constant, amplitude: 2, start: 32, end: 37}
  - {axis: longitudinal, shape: constant, amplitude: -3.571, start: 45, end: 52}
speed_profile:
  - {t: 0, speed: 15}
  - {t: 12, speed: 15}
  - {t: 17, speed: 25}
  - {t: 32, speed: 25}
  - {t: 37, speed: 35}
  - {t: 45, speed: 35}
  - {t: 52, speed: 10}
  - {t: 60, speed: 10}
metrics: {start: 1}
suite: {family: mixed, vehicles: [quarter, full], case: {kind: mixed, speed: 15, size: null}}
