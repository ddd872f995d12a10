# cosine pothole (Eq 2.28, negative) 5 cm deep, 0.8 m long at 12 m/s, at t = 1 s, left track only
name: pothole-left-0.05x0.8-12
description: "cosine pothole (Eq 2.28, negative) 5 cm deep, 0.8 m long at 12 m/s, at t = 1 s, left track only"
vehicle: full
speed: 12            # m/s
duration: 4.06667          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: -0.05, bump_length: 0.8, at: 12, length: 48.8, tracks: left}
metrics: {start: 0.5}
suite: {family: manoeuvre, vehicles: [full], case: {kind: pothole-left, speed: 12, size: "0.05x0.8"}}
