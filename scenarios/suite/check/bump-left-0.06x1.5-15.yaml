# cosine bump (Eq 2.28) 6 cm high, 1.5 m long at 15 m/s, at t = 1 s, left track only
name: bump-left-0.06x1.5-15
description: "cosine bump (Eq 2.28) 6 cm high, 1.5 m long at 15 m/s, at t = 1 s, left track only"
vehicle: full
speed: 15            # m/s
duration: 4.1          # s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: 0.06, bump_length: 1.5, at: 15, length: 61.5, tracks: left}
metrics: {start: 0.5}
suite: {family: manoeuvre, vehicles: [full], case: {kind: bump-left, speed: 15, size: "0.06x1.5"}}
