# cosine pothole (Eq 2.28, negative) 7 cm deep, 1 m long at 8 m/s, at t = 1 s, both tracks
name: pothole-0.07x1.0-8
description: "cosine pothole (Eq 2.28, negative) 7 cm deep, 1 m long at 8 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 8            # m/s
duration: 4.125          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: -0.07, bump_length: 1, at: 8, length: 33, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: pothole, speed: 8, size: "0.07x1.0"}}
