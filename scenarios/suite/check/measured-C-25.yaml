# The file-road path of the suite (issue 20): opencrg written by bench/make_suite.py
name: measured-C-25
description: "road read from roads/check-measured-C.crg (OpenCRG KRBI): NOT measured, synthetic ISO 8608 class C tracks (seed 201); no real measured road is available to the project"
vehicle: quarter
speed: 25            # m/s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: profile, file: ../roads/check-measured-C.crg, format: opencrg, duration: 20}
metrics: {start: 1}
suite: {family: random, vehicles: [quarter, full], case: {kind: measured-C, speed: 25, size: null}}
