"""HealthMonitor and TravelPlausibility: the mode logic, without a bus or a clock."""

from __future__ import annotations

import itertools
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.config import CORNERS, SafetyConfig
from semiactive.daemon.health import (
    OK,
    CurrentRamp,
    HealthInputs,
    HealthMonitor,
    SignalHealth,
    TravelPlausibility,
)
from semiactive.firmware_interface.frames import ControllerMode as M

STALE = SignalHealth(False, "stale")
SAFETY = SafetyConfig(failsafe_current=2.0, recover_cycles=1, current_ramp_rate=1e9)
"""The mode logic alone: recovery after one valid cycle, currents change over at once (the
debounce and the ramp have their own tests below, with the shipped defaults)."""
DEFAULTS = SafetyConfig()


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
    assert c.describe() == "corner fr: travel valid again for 1 cycle: controlled"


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


# ---- degradation (issue 14.2): debounce, hold, ramp, waiting notes -----------------------

LOST = SignalHealth(False, "lost: no valid frame for 10.5 ms, 11 frames rejected (crc 11)")
HELD = SignalHealth(True, valid=False, usable=False)
"""Not lost (within timeout_periods), not strictly valid, too old to control on."""


def active(safety: SafetyConfig = DEFAULTS) -> HealthMonitor:
    h = HealthMonitor(safety, wait_grace_cycles=5)
    h.start()
    for _ in range(safety.recover_cycles):
        h.update(inputs())
    assert h.mode == M.ACTIVE
    return h


def test_recovery_needs_recover_cycles_valid_cycles_in_a_row() -> None:
    h = active()
    [t] = h.update(inputs(imu=LOST))
    assert t.new == M.FAILSAFE and t.reason == f"IMU {LOST.reason}"
    m = DEFAULTS.recover_cycles
    for _ in range(m - 1):
        assert h.update(inputs()) == []
    # one cycle not strictly valid (held over a late frame) restarts the count
    assert h.update(inputs(imu=HELD)) == [] and h.mode == M.FAILSAFE
    for _ in range(m - 1):
        assert h.update(inputs()) == []
    [t] = h.update(inputs())
    assert (t.old, t.new) == (M.FAILSAFE, M.ACTIVE)
    assert t.reason == f"recovered: all signals valid for {m} cycles"


def test_a_held_signal_changes_no_mode() -> None:
    h = active()
    for _ in range(50):
        assert h.update(inputs(imu=HELD, travel=(HELD,) * 4, amp=HELD)) == []
    assert h.mode == M.ACTIVE and h.corner_failsafe == [False] * 4


def test_a_cleared_amplifier_fault_and_a_corner_recover_after_recover_cycles() -> None:
    h = active()
    h.update(inputs(faults=8))
    for _ in range(DEFAULTS.recover_cycles - 1):
        h.update(inputs())
    assert h.mode == M.FAILSAFE
    h.update(inputs())
    assert h.mode == M.ACTIVE
    h.update(inputs(travel=(OK, LOST, OK, OK)))
    assert h.mode == M.DEGRADED and h.corner_failsafe == [False, True, False, False]
    for _ in range(DEFAULTS.recover_cycles - 1):
        h.update(inputs())
    assert h.corner_failsafe == [False, True, False, False]
    out = h.update(inputs())
    assert [(t.new, t.corner) for t in out] == [(M.ACTIVE, None), (M.ACTIVE, "fr")]


def _max_step(seq: list[list[float]]) -> float:
    pairs = itertools.pairwise(seq)
    return max(max(abs(a - b) for a, b in zip(x, y, strict=True)) for x, y in pairs)


def test_no_mode_change_is_a_current_step() -> None:
    """WAIT_SENSORS -> ACTIVE -> FAILSAFE -> ACTIVE -> DEGRADED -> ACTIVE with demands at both
    ends of the range: every cycle-to-cycle change across a change-over is within the ramp."""
    h = HealthMonitor(DEFAULTS, wait_grace_cycles=5, dt=1e-3)
    h.start()
    step = DEFAULTS.current_ramp_rate * 1e-3
    script = (
        [inputs(imu=LOST)] * 5
        + [inputs()] * 60
        + [inputs(imu=LOST)] * 40
        + [inputs()] * 60
        + [inputs(travel=(LOST, OK, OK, OK))] * 40
        + [inputs()] * 60
    )
    out, modes = [], []
    for k, inp in enumerate(script):
        h.update(inp)
        modes.append(h.mode)
        demand = [4.2, 0.0, 4.2, 0.0] if (k // 7) % 2 else [0.0, 4.2, 0.0, 4.2]
        out.append(h.currents(demand, controlled=True))
    assert {M.ACTIVE, M.FAILSAFE, M.DEGRADED} <= set(modes)
    changes = [k for k in range(1, len(modes)) if modes[k] != modes[k - 1]]
    assert len(changes) == 5
    for k in changes:
        # from the cycle before the change until the ramp has caught up
        window = out[k - 1 : k + 30]
        assert _max_step(window) <= step + 1e-12, (k, modes[k], window[:4])
    # FAILSAFE reached its failsafe current within ceil(2.2 A / step) cycles of the change
    fs_at = changes[1]
    assert modes[fs_at] == M.FAILSAFE
    assert out[fs_at + round(2.2 / step)] == [2.0] * 4


def test_a_paused_control_step_ramps_to_failsafe_without_a_mode_change() -> None:
    h = active()
    for _ in range(30):
        h.currents([0.0] * 4, controlled=True)
    assert h.currents([0.0] * 4) == [0.0] * 4
    seq = [h.currents([0.0] * 4, controlled=False) for _ in range(25)]
    assert seq[0] == [0.1] * 4 and seq[-1] == [2.0] * 4 and h.mode == M.ACTIVE
    assert _max_step([[0.0] * 4, *seq]) <= 0.1 + 1e-12


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=4, max_size=4),
            st.lists(st.booleans(), min_size=4, max_size=4),
        ),
        min_size=1,
        max_size=60,
    )
)
def test_the_ramp_output_is_always_finite_and_never_steps_on_a_change_over(
    cycles: list[tuple[list[float], list[bool]]],
) -> None:
    ramp = CurrentRamp(2.0, 0.1)
    prev, prev_src = [2.0] * 4, [False] * 4
    for demanded, src in cycles:
        out = ramp.step(demanded, src)
        for i in range(4):
            assert math.isfinite(out[i])
            if src[i] != prev_src[i]:  # a change-over starts: at most one step
                # (+ the rounding of a step taken from a current as large as 1e13 A: the
                # generated demands are any float, the map's inverse gives [0, i_max])
                ulp = math.ulp(max(abs(prev[i]), abs(out[i])))
                assert abs(out[i] - prev[i]) <= 0.1 + 1e-9 + 2 * ulp
            if not src[i] and not ramp.ramping[i]:
                assert out[i] == 2.0
        prev, prev_src = out, src


def test_wait_sensors_notes_what_is_missing_every_report_interval() -> None:
    h = HealthMonitor(DEFAULTS, wait_grace_cycles=5, dt=1e-3, wait_report_cycles=1000)
    h.start()
    missing = inputs(
        imu=SignalHealth(False, "not received yet (stale: no frame arrived)"),
        travel=(SignalHealth(False, "not received yet (stale: no frame arrived)"),) * 4,
    )
    for _ in range(999):
        h.update(missing)
    assert h.notes == []
    h.update(missing)
    [note] = h.notes
    assert note.startswith("still in WAIT_SENSORS after 1 s, waiting for: ")
    assert "IMU not received yet" in note and "travel (all corners) not received yet" in note
    assert "amplifier" not in note
    h.notes.clear()
    for _ in range(1000):
        h.update(inputs(travel=(OK, OK, LOST, OK), amp=LOST))
    [note] = h.notes
    assert "after 2 s" in note and "IMU" not in note
    assert f"amplifier status {LOST.reason}" in note and f"travel rl {LOST.reason}" in note
    assert h.mode == M.WAIT_SENSORS


def test_the_ramp_is_a_rate_cycles_further_apart_move_further() -> None:
    """The IMU trigger's backup cycles (a silent IMU) come every command_timeout / 2 = 10 ms:
    the change-over still takes ~22 ms, not 22 backup cycles."""
    h = active()
    for _ in range(30):
        h.currents([0.0] * 4, controlled=True)
    assert h.currents([0.0] * 4, controlled=True) == [0.0] * 4
    seq = [h.currents([0.0] * 4, controlled=False, elapsed=0.01) for _ in range(3)]
    assert [round(x[0], 9) for x in seq] == [1.0, 2.0, 2.0]
    # a long stall does not make a step: one step covers at most the coil time constant
    for _ in range(30):
        h.currents([0.0] * 4, controlled=True)
    assert h.currents([0.0] * 4, controlled=False, elapsed=0.5) == [1.0] * 4
    # a bad elapsed time falls back to one period
    assert h.currents([0.0] * 4, controlled=True, elapsed=math.nan) == [0.9] * 4
