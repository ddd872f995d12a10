# cosine bump (Eq 2.28) 8 cm high, 2 m long at 12 m/s, at t = 1 s, both tracks
name: bump-0.08x2.0-12
description: "cosine bump (Eq 2.28) 8 cm high, 2 m long at 12 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 12            # m/s
duration: 4.16667          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: 0.08, bump_length: 2, at: 12, length: 50, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: bump, speed: 12, size: "0.08x2.0"}}
