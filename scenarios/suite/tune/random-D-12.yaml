# ISO 8608 class D (spectral, Eq 2.24) for 20 s at 12 m/s
name: random-D-12
description: "ISO 8608 class D (spectral, Eq 2.24) for 20 s at 12 m/s"
vehicle: quarter
speed: 12            # m/s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: iso8608, class: D, duration: 20}
metrics: {start: 1}
suite: {family: random, vehicles: [quarter, full], case: {kind: iso8608-D, speed: 12, size: null}}
