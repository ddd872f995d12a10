# Thesis section 4.5 / Fig 4.10: a cosine bump (Eq 2.28) 6 cm high and 1.5 m long at 10 m/s,
# starting at t = 0.5 s (5 m), across both tracks; 3 s in all so the body settles.
name: bump
description: cosine bump 6 cm high, 1.5 m long at 10 m/s, starting at t = 0.5 s (thesis Fig 4.10)
vehicle: quarter
speed: 10.0            # m/s
duration: 3.0          # s
seed: 1
road:
  segments:
    - {kind: bump, height: 0.06, bump_length: 1.5, at: 5.0, length: 30.0, tracks: both}
metrics:
  start: 0.0
