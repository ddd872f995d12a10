# cosine bump (Eq 2.28) 6 cm high, 1.5 m long at 10 m/s, at t = 1 s, both tracks
name: bump-0.06x1.5-10
description: "cosine bump (Eq 2.28) 6 cm high, 1.5 m long at 10 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 10            # m/s
duration: 4.15          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: 0.06, bump_length: 1.5, at: 10, length: 41.5, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: bump, speed: 10, size: "0.06x1.5"}}
