# cosine pothole (Eq 2.28, negative) 2.5 cm deep, 0.4 m long at 35 m/s, at t = 1 s, both tracks
name: pothole-0.025x0.4-35
description: "cosine pothole (Eq 2.28, negative) 2.5 cm deep, 0.4 m long at 35 m/s, at t = 1 s, both tracks"
vehicle: quarter
speed: 35            # m/s
duration: 4.01143          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: -0.025, bump_length: 0.4, at: 35, length: 140.4, tracks: both}
metrics: {start: 0.5}
suite: {family: event, vehicles: [quarter, full], case: {kind: pothole, speed: 35, size: "0.025x0.4"}}
