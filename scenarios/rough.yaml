# Thesis section 4.5 / Fig 4.9: smooth road (ISO 8608 class A) for 20 s, then class C for 20 s,
# at 15 m/s. Metrics from t = 1 s (estimator and Wk filters settled) to the end.
name: rough
description: ISO 8608 class A for 20 s then class C for 20 s at 15 m/s (thesis Fig 4.9)
vehicle: quarter
speed: 15.0            # m/s
seed: 1
road:
  dx: 0.01             # m
  tracks: independent  # left and right profiles differ (full car)
  segments:
    - {kind: iso8608, class: A, duration: 20.0, method: spectral}
    - {kind: iso8608, class: C, duration: 20.0, method: spectral}
metrics:
  start: 1.0
