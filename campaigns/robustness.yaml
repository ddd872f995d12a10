# Robustness of the controllers on the rough road (issue 11 section 4): every controller,
# nominal and perturbed, over 6 seeds, plus the passive front it is measured against.
#   semiactive sim campaign plan campaigns/robustness.yaml
#   semiactive sim campaign run  campaigns/robustness.yaml --out results/robustness
#   semiactive sim campaign report results/robustness --out results/robustness/plots
name: robustness
description: controllers on the rough road under latency, noise, sensor rate, mass and map error
jobs:
  - name: front-rough
    kind: front
    scenario: rough
    vehicle: quarter
    seeds: 6
  - name: perturbed
    kind: simulate
    scenario: rough
    vehicle: quarter
    controller: [adaptive, adaptive_literal, skyhook, groundhook]
    seed: {start: 1, stop: 6}
    perturbation:
      latency: [0.0, 0.005]          # s between sampling and actuation
      noise_scale: [1, 10]           # x every sensor's noise rms
      sensor_rate_hz: [null, 200]    # IMU and travel rate; null = 1 kHz
  - name: mass-and-map
    kind: simulate
    scenario: rough
    vehicle: quarter
    controller:
      - adaptive
      - {preset: constant_current, setting: [1.0, 1.35, 2.0]}   # A
      - {preset: linear, setting: [1500, 2500]}                 # N s/m
    seed: {start: 1, stop: 6}
    perturbation:
      sprung_mass_scale: [0.8, 1.0, 1.2]   # plant only, the controller is not told
      map_scale: [0.9, 1.0, 1.1]           # true damper force / the controller's map
