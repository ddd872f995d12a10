"""HealthMonitor and TravelPlausibility: the mode logic, without a bus or a clock."""

from __future__ import annotations

from semiactive.config import CORNERS, SafetyConfig
from semiactive.daemon.health import (
    OK,
    HealthInputs,
    HealthMonitor,
    SignalHealth,
    TravelPlausibility,
)
from semiactive.firmware_interface.frames import ControllerMode as M

STALE = SignalHealth(False, "stale")
SAFETY = SafetyConfig(failsafe_current=2.0)


def inputs(
    imu: SignalHealth = OK,
    travel: tuple[SignalHealth, ...] = (OK, OK, OK, OK),
    amp: SignalHealth = OK,
    faults: int = 0,
) -> HealthInputs:
    return HealthInputs(imu, travel, amp, faults, "open_coil on rr" if faults else "")


def started(grace: int = 5) -> HealthMonitor:
    h = HealthMonitor(SAFETY, wait_grace_cycles=grace)
    [t] = h.start()
    assert (t.old, t.new) == (M.INIT, M.WAIT_SENSORS)
    return h


def test_init_waits_for_start_and_every_corner_is_failsafe_until_active() -> None:
    h = HealthMonitor(SAFETY)
    assert h.update(inputs()) == [] and h.mode == M.INIT
    h.start()
    assert h.start() == []  # only once
    assert h.currents([0.5, 1.0, 1.5, 3.0]) == [2.0] * 4
    [t] = h.update(inputs())
    assert (t.old, t.new, t.reason) == (M.WAIT_SENSORS, M.ACTIVE, "sensors valid")
    assert h.currents([0.5, 1.0, 1.5, 3.0]) == [0.5, 1.0, 1.5, 3.0]
    assert h.controlling


def test_wait_sensors_does_not_flap_while_sensors_come_up() -> None:
    h = started(grace=3)
    assert h.update(inputs(imu=STALE)) == []
    assert h.update(inputs(travel=(OK, STALE, OK, OK))) == []  # grace: still waiting
    assert h.mode == M.WAIT_SENSORS
    for _ in range(2):
        h.update(inputs(travel=(OK, STALE, OK, OK)))
    # Grace over with one travel sensor still missing: control the other three.
    [t] = h.update(inputs(travel=(OK, STALE, OK, OK)))
    assert t.new == M.DEGRADED and "fr stale" in t.reason
    assert h.currents([1.0] * 4) == [1.0, 2.0, 1.0, 1.0]


def test_stale_imu_fails_all_corners_safe_and_recovers() -> None:
    h = started()
    h.update(inputs())
    [t] = h.update(inputs(imu=STALE))
    assert (t.old, t.new) == (M.ACTIVE, M.FAILSAFE) and t.reason == "IMU stale"
    assert h.currents([0.1, 0.2, 0.3, 0.4]) == [2.0] * 4
    assert not h.controlling
    assert h.update(inputs(imu=STALE)) == []  # no repeated event while it stays stale
    [t] = h.update(inputs())
    assert (t.old, t.new) == (M.FAILSAFE, M.ACTIVE) and t.reason.startswith("recovered")


def test_amplifier_fault_bits_or_stale_status_mean_failsafe() -> None:
    h = started()
    h.update(inputs())
    [t] = h.update(inputs(faults=8))
    assert t.new == M.FAILSAFE and "0x8" in t.reason and "open_coil on rr" in t.reason
    h.update(inputs())
    [t] = h.update(inputs(amp=SignalHealth(False, "stale")))
    assert t.new == M.FAILSAFE and "amplifier status stale" in t.reason


def test_one_bad_travel_corner_degrades_only_that_corner() -> None:
    h = started()
    h.update(inputs())
    t, corner = h.update(inputs(travel=(OK, OK, STALE, OK)))
    assert (t.new, t.corner) == (M.DEGRADED, None) and "rl stale" in t.reason
    assert corner.corner == "rl" and "failsafe current 2 A" in corner.reason
    assert h.corner_failsafe == [False, False, True, False]
    assert h.currents([1.0, 1.1, 1.2, 1.3]) == [1.0, 1.1, 2.0, 1.3]
    # A second corner goes bad while DEGRADED: a corner event, no mode event.
    out = h.update(inputs(travel=(STALE, OK, STALE, OK)))
    assert [(x.corner, x.new) for x in out] == [("fl", M.DEGRADED)]
    out = h.update(inputs())
    assert [x.corner for x in out] == [None, "fl", "rl"]
    assert out[0].new == M.ACTIVE and h.corner_failsafe == [False] * 4


def test_no_travel_at_all_is_failsafe_not_degraded() -> None:
    h = started()
    h.update(inputs())
    [t] = h.update(inputs(travel=(STALE,) * 4))
    assert t.new == M.FAILSAFE and "no valid travel" in t.reason


def test_transitions_describe_themselves() -> None:
    h = started()
    [t] = h.update(inputs(imu=OK))
    assert t.describe() == "mode WAIT_SENSORS -> ACTIVE: sensors valid"
    h.update(inputs(travel=(OK, STALE, OK, OK)))
    [c] = [x for x in h.update(inputs()) if x.corner]
    assert c.describe() == "corner fr: travel valid again: controlled"


def _feed(p: TravelPlausibility, frames: list[tuple[float, ...]]) -> None:
    for f in frames:
        p.update(f)


def test_a_stuck_corner_is_found_and_recovers_after_valid_after_frames() -> None:
    p = TravelPlausibility(SafetyConfig(valid_after=3), stuck_frames=10)
    moving = [tuple(1e-4 * ((k + i) % 7) for i in range(4)) for k in range(30)]
    _feed(p, moving)
    assert all(p.health(i).ok for i in range(4))
    # fl freezes while the others move: stuck after 10 frames of the same value.
    frozen = [(moving[-1][0], *m[1:]) for m in moving]
    _feed(p, frozen[:9])
    assert p.health(0).ok
    _feed(p, frozen[9:11])
    assert not p.health(0).ok and "stuck" in p.health(0).reason
    assert all(p.health(i).ok for i in (1, 2, 3))
    # It moves again: good after valid_after frames that are not stuck.
    _feed(p, moving[:2])
    assert not p.health(0).ok
    _feed(p, moving[2:3])
    assert p.health(0).ok


def test_a_parked_car_is_not_stuck() -> None:
    p = TravelPlausibility(SAFETY, stuck_frames=10)
    _feed(p, [(0.01, -0.02, 0.0, 0.005)] * 100)
    assert [p.health(i).ok for i in range(len(CORNERS))] == [True] * 4
