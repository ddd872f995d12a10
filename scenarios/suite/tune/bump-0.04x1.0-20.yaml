# cosine bump (Eq 2.28) 4 cm high, 1 m long at 20 m/s, at t = 1 s, both tracks
name: bump-0.04x1.0-20
description: "cosine bump (Eq 2.28) 4 cm high, 1 m long at 20 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 20            # m/s
duration: 4.05          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: 0.04, bump_length: 1, at: 20, length: 81, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: bump, speed: 20, size: "0.04x1.0"}}
