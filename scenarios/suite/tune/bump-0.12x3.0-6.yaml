# cosine bump (Eq 2.28) 12 cm high, 3 m long at 6 m/s, at t = 1 s, both tracks
name: bump-0.12x3.0-6
description: "cosine bump (Eq 2.28) 12 cm high, 3 m long at 6 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 6            # m/s
duration: 4.5          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: 0.12, bump_length: 3, at: 6, length: 27, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: bump, speed: 6, size: "0.12x3.0"}}
