"""semiactive.hil_sim: the simulated vehicle and its offline evaluation (docs/hil_sim.md).

plant (quarter car Eq 4.1-4.2, 7-DOF full car Fig 6.1), amplifier (the firmware interface's
AmplifierContract), sensors, roads (ISO 8608, Eq 2.27/2.28), scenario (YAML), simulate (the
offline closed loop and open-loop calibration runs), metrics, compare (Table 5.1, Fig 4.9/4.10),
node/faults (the HIL vehicle node), cli (``semiactive sim``).
"""
