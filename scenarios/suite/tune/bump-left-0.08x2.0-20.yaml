# cosine bump (Eq 2.28) 8 cm high, 2 m long at 20 m/s, at t = 1 s, left track only
name: bump-left-0.08x2.0-20
description: "cosine bump (Eq 2.28) 8 cm high, 2 m long at 20 m/s, at t = 1 s, left track only"
vehicle: full
speed: 20            # m/s
duration: 4.1          # s
seed: 101               # the suite runs every seed of its set
road:
  segments:
    - {kind: bump, height: 0.08, bump_length: 2, at: 20, length: 82, tracks: left}
metrics: {start: 0.5}
suite: {family: manoeuvre, vehicles: [full], case: {kind: bump-left, speed: 20, size: "0.08x2.0"}}
