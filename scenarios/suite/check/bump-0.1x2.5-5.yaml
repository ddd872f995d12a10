# cosine bump (Eq 2.28) 10 cm high, 2.5 m long at 5 m/s, at t = 1 s, both tracks
name: bump-0.1x2.5-5
description: "cosine bump (Eq 2.28) 10 cm high, 2.5 m long at 5 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 5            # m/s
duration: 4.5          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: 0.1, bump_length: 2.5, at: 5, length: 22.5, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: bump, speed: 5, size: "0.1x2.5"}}
