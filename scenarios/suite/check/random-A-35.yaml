# ISO 8608 class A (spectral, Eq 2.24) for 20 s at 35 m/s
name: random-A-35
description: "ISO 8608 class A (spectral, Eq 2.24) for 20 s at 35 m/s"
vehicle: quarter
speed: 35            # m/s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: iso8608, class: A, duration: 20}
metrics: {start: 1}
suite: {family: random, vehicles: [quarter, full], case: {kind: iso8608-A, speed: 35, size: null}}
