# cosine pothole (Eq 2.28, negative) 4 cm deep, 0.6 m long at 10 m/s, at t = 1 s, left track only
name: pothole-left-0.04x0.6-10
description: "cosine pothole (Eq 2.28, negative) 4 cm deep, 0.6 m long at 10 m/s, at t = 1 s, left track only"
vehicle: full
speed: 10            # m/s
duration: 4.06          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: -0.04, bump_length: 0.6, at: 10, length: 40.6, tracks: left}
metrics: {start: 0.5}
suite: {family: manoeuvre, vehicles: [full], case: {kind: pothole-left, speed: 10, size: "0.04x0.6"}}
