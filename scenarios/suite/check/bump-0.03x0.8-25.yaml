# cosine bump (Eq 2.28) 3 cm high, 0.8 m long at 25 m/s, at t = 1 s, both tracks
name: bump-0.03x0.8-25
description: "cosine bump (Eq 2.28) 3 cm high, 0.8 m long at 25 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 25            # m/s
duration: 4.032          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: 0.03, bump_length: 0.8, at: 25, length: 100.8, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: bump, speed: 25, size: "0.03x0.8"}}
