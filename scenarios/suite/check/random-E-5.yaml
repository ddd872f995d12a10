# ISO 8608 class E (spectral, Eq 2.24) for 20 s at 5 m/s
name: random-E-5
description: "ISO 8608 class E (spectral, Eq 2.24) for 20 s at 5 m/s"
vehicle: quarter
speed: 5            # m/s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: iso8608, class: E, duration: 20}
metrics: {start: 1}
suite: {family: random, vehicles: [quarter, full], case: {kind: iso8608-E, speed: 5, size: null}}
