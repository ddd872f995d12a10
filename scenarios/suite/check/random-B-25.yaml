# ISO 8608 class B (spectral, Eq 2.24) for 20 s at 25 m/s
name: random-B-25
description: "ISO 8608 class B (spectral, Eq 2.24) for 20 s at 25 m/s"
vehicle: quarter
speed: 25            # m/s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: iso8608, class: B, duration: 20}
metrics: {start: 1}
suite: {family: random, vehicles: [quarter, full], case: {kind: iso8608-B, speed: 25, size: null}}
