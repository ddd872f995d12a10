# Calibration manoeuvre of thesis section 5.3: harsh periodic accelerating and braking in a
# straight line on a good road, to sweep the rattle velocity of every damper. The damper
# currents come from the caller (a constant-current schedule), not from a controller.
name: pitching
description: periodic accelerating and braking (+-4 m/s^2, 2 s period) on class A road, 10 m/s
vehicle: full
speed: 10.0            # m/s (held constant: the speed change is not modelled)
duration: 20.0         # s
seed: 3
road:
  segments:
    - {kind: iso8608, class: A, length: 220.0}
manoeuvres:
  - {axis: longitudinal, shape: square, amplitude: 4.0, period: 2.0, rise_time: 0.15, start: 1.0}
metrics:
  start: 1.0
