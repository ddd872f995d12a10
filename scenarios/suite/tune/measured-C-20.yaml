# The file-road path of the suite (issue 20): csv written by bench/make_suite.py
name: measured-C-20
description: "road read from roads/tune-measured-C.csv (CSV): NOT measured, synthetic ISO 8608 class C tracks (seed 101); no real measured road is available to the project"
vehicle: quarter
speed: 20            # m/s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: profile, file: ../roads/tune-measured-C.csv, format: csv, duration: 20}
metrics: {start: 1}
suite: {family: random, vehicles: [quarter, full], case: {kind: measured-C, speed: 20, size: null}}
