# cosine pothole (Eq 2.28, negative) 3 cm deep, 0.5 m long at 28 m/s, at t = 1 s, both tracks
name: pothole-0.03x0.5-28
description: "cosine pothole (Eq 2.28, negative) 3 cm deep, 0.5 m long at 28 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 28            # m/s
duration: 4.01786          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: -0.03, bump_length: 0.5, at: 28, length: 112.5, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: pothole, speed: 28, size: "0.03x0.5"}}
