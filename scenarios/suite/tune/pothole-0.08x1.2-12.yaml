# cosine pothole (Eq 2.28, negative) 8 cm deep, 1.2 m long at 12 m/s, at t = 1 s, both tracks
name: pothole-0.08x1.2-12
description: "cosine pothole (Eq 2.28, negative) 8 cm deep, 1.2 m long at 12 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 12            # m/s
duration: 4.1          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: -0.08, bump_length: 1.2, at: 12, length: 49.2, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: pothole, speed: 12, size: "0.08x1.2"}}
