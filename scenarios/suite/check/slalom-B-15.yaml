# slalom: lateral acceleration +-4 m/s^2, 3 s period on an ISO 8608 class B road at 15 m/s (the speed is held: the manoeuvre only pitches/rolls the body)
name: slalom-B-15
description: "slalom: lateral acceleration +-4 m/s^2, 3 s period on an ISO 8608 class B road at 15 m/s (the speed is held: the manoeuvre only pitches/rolls the body)"
vehicle: full
speed: 15            # m/s
seed: 201               # the suite runs every seed of its set
road:
  segments:
    - {kind: iso8608, class: B, duration: 20}
manoeuvres:
  - {axis: lateral, shape: sine, amplitude: 4.0, period: 3.0, start: 1.0}
metrics: {start: 1}
suite: {family: manoeuvre, vehicles: [full], case: {kind: slalom, speed: 15, size: null}}
