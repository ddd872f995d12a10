# cosine pothole (Eq 2.28, negative) 5 cm deep, 0.8 m long at 20 m/s, at t = 1 s, both tracks
name: pothole-0.05x0.8-20
description: "cosine pothole (Eq 2.28, negative) 5 cm deep, 0.8 m long at 20 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 20            # m/s
duration: 4.04          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: -0.05, bump_length: 0.8, at: 20, length: 80.8, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: pothole, speed: 20, size: "0.05x0.8"}}
