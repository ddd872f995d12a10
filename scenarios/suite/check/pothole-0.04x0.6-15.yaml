# cosine pothole (Eq 2.28, negative) 4 cm deep, 0.6 m long at 15 m/s, at t = 1 s, both tracks
name: pothole-0.04x0.6-15
description: "cosine pothole (Eq 2.28, negative) 4 cm deep, 0.6 m long at 15 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 15            # m/s
duration: 4.04          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: -0.04, bump_length: 0.6, at: 15, length: 60.6, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: pothole, speed: 15, size: "0.04x0.6"}}
