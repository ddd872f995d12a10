# braking and accelerating +-3 m/s^2 (5 s period, 0.3 s swing) on an ISO 8608 class B road at 10 m/s (the speed is held: the manoeuvre only pitches/rolls the body)
name: brake-accel-B-10
description: "braking and accelerating +-3 m/s^2 (5 s period, 0.3 s swing) on an ISO 8608 class B road at 10 m/s (the speed is held: the manoeuvre only pitches/rolls the body)"
vehicle: full
speed: 10            # m/s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: iso8608, class: B, duration: 20}
manoeuvres:
  - {axis: longitudinal, shape: square, amplitude: 3.0, period: 5.0, rise_time: 0.3, start: 1.0}
metrics: {start: 1}
suite: {family: manoeuvre, vehicles: [full], case: {kind: brake-accel, speed: 10, size: null}}
