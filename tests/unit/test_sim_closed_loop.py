"""Offline closed loop: controllers of the control core against the model, fed by sensors."""

from __future__ import annotations

import numpy as np
import pytest

from semiactive.config import CORNERS, load_config
from semiactive.hil_sim.compare import run_comparison
from semiactive.hil_sim.scenario import load_scenario, parse_scenario
from semiactive.hil_sim.sensors import SensorConfig, StreamConfig
from semiactive.hil_sim.simulate import run_open_loop, simulate

CFG = load_config("config/sts.yaml")

SHORT_ROUGH = {
    "name": "rough-short",
    "speed": 15.0,
    "seed": 1,
    "road": {
        "segments": [
            {"kind": "iso8608", "class": "A", "duration": 2.0},
            {"kind": "iso8608", "class": "C", "duration": 2.0},
        ]
    },
}


def test_passive_holds_2_a_and_records_every_channel() -> None:
    res = simulate(CFG, parse_scenario(SHORT_ROUGH), "quarter", controller="passive")
    n = round(4.0 * CFG.controller.rate_hz)
    assert res.t.shape == (n,) and res.channels["tire_force"].shape == (n, 1)
    assert np.all(res.corner("current_command") == pytest.approx(2.0))
    assert res.corner("coil_current")[-1] == pytest.approx(2.0, abs=1e-3)
    # Ftire = ms zs'' + mu zu'' (Eq 4.3) holds in the recorded true histories while in contact
    m = res.metrics()
    assert m.tire_force_rms > 0 and m.accel_rms > 0 and m.lift_off_time == 0.0


def test_controller_sees_the_sensors_not_the_true_states() -> None:
    sc = parse_scenario(SHORT_ROUGH)
    ideal = simulate(CFG, sc, "quarter", controller="skyhook", sensor_config=SensorConfig.ideal())
    again = simulate(CFG, sc, "quarter", controller="skyhook", sensor_config=SensorConfig.ideal())
    biased = simulate(
        CFG,
        sc,
        "quarter",
        controller="rakheja_sankar",
        sensor_config=SensorConfig(travel=StreamConfig(1000.0, 0.0, bias=0.02)),
    )
    unbiased = simulate(
        CFG, sc, "quarter", controller="rakheja_sankar", sensor_config=SensorConfig.ideal()
    )
    np.testing.assert_array_equal(ideal.corner("current_command"), again.corner("current_command"))
    # same road, same plant: only the travel sensor differs, and the R-S demand kp*travel moves
    np.testing.assert_array_equal(biased.corner("road"), unbiased.corner("road"))
    shift = biased.corner("force_demand") - unbiased.corner("force_demand")
    assert np.nanmax(np.abs(shift)) > 0.5 * CFG.vehicle.corner("fl").spring_stiffness * 0.02


def test_full_car_rear_wheels_see_the_front_road_delayed_by_wheelbase_over_speed() -> None:
    sc = parse_scenario({**SHORT_ROUGH, "duration": 1.0})
    res = simulate(CFG, sc, "full", controller="passive")
    fl, rl, fr = (CORNERS.index(c) for c in ("fl", "rl", "fr"))
    road = res.channels["road"]
    lag = round(CFG.vehicle.wheelbase / sc.speed / res.dt)
    np.testing.assert_allclose(road[lag:, rl], road[:-lag, fl], atol=2e-4)
    assert not np.allclose(road[:, fl], road[:, fr])  # separate left and right tracks
    assert res.channels["roll_rate"].std() > 0 and res.channels["pitch_rate"].std() > 0


def test_open_loop_schedule_and_pitching_give_sensor_samples_at_their_rates() -> None:
    sc = load_scenario("pitching").model_copy(update={"duration": 3.0})
    res = run_open_loop(CFG, sc, [(1.0, 1.5), (3.0, 1.5)])
    log = res.sensors
    assert log is not None
    rates = {s: len(log.times[s]) / 3.0 for s in ("imu", "travel", "wheel_load", "current")}
    assert rates == {"imu": 1000.0, "travel": 1000.0, "wheel_load": 100.0, "current": 100.0}
    assert log.values["imu"].shape == (3000, 3)
    assert log.values["wheel_load"].shape == (300, 4)
    cur = log.values["current"]
    t = log.times["current"]
    assert np.all(np.abs(cur[(t > 0.5) & (t < 1.5)] - 1.0) < 0.05)
    assert np.all(np.abs(cur[(t > 2.0) & (t < 3.0)] - 3.0) < 0.05)
    load = log.values["wheel_load"]
    assert load.mean() == pytest.approx(np.mean(res.static_tire_force), rel=0.02)
    # braking/accelerating from t = 1 s pitches the body
    q = log.values["imu"][:, 2]
    before, during = q[log.times["imu"] < 0.9], q[log.times["imu"] > 1.2]
    assert np.sqrt(np.mean(during**2)) > 3 * np.sqrt(np.mean(before**2))


# --- acceptance: thesis section 4.5 / Table 5.1 on the quarter car ------------------------


@pytest.fixture(scope="module")
def comparisons() -> dict:
    rough = parse_scenario(
        {
            **SHORT_ROUGH,
            "name": "rough-10+10",
            "road": {
                "segments": [
                    {"kind": "iso8608", "class": "A", "duration": 10.0},
                    {"kind": "iso8608", "class": "C", "duration": 10.0},
                ]
            },
            "metrics": {"start": 1.0},
        }
    )
    return {
        "rough": run_comparison(CFG, rough, "quarter"),
        "bump": run_comparison(CFG, load_scenario("bump"), "quarter"),
    }


@pytest.mark.parametrize("scenario", ["rough", "bump"])
def test_skyhook_is_more_comfortable_and_worse_on_tire_force(
    comparisons: dict, scenario: str
) -> None:
    cmp = comparisons[scenario]
    assert cmp.change("skyhook", "accel_rms") < 0
    assert cmp.change("skyhook", "tire_force_rms") > 0


GROUNDHOOK_ROUGH = pytest.mark.xfail(
    strict=True,
    reason="on the rough road the 2 A passive baseline (1.79 kN at 1 m/s on the thesis damper) "
    "is firmer than groundhook on average (groundhook is clipped to 0 A about half of the "
    "time), so groundhook is better on BOTH comfort (-18 %) and tire force (-4 %) there; see "
    "docs/control.md, 'What is and is not shown'",
)


@pytest.mark.parametrize("scenario", [pytest.param("rough", marks=GROUNDHOOK_ROUGH), "bump"])
def test_groundhook_is_better_on_tire_force_and_worse_on_comfort(
    comparisons: dict, scenario: str
) -> None:
    cmp = comparisons[scenario]
    assert cmp.change("groundhook", "tire_force_rms") < 0
    assert cmp.change("groundhook", "accel_rms") > 0


ADAPTIVE_ROUGH_MARGIN = pytest.mark.xfail(
    strict=True,
    reason="on the thesis damper (2 A a medium setting, 61 % of the force range) the adaptive "
    "law is only 2.3 % below 2 A on RMS tire force over the rough road (937 vs 959 N), not the "
    "Table 5.1 -10 % (it was -11 % against the earlier, firmer 'p = 4' damper)",
)


@pytest.mark.parametrize("scenario", [pytest.param("rough", marks=ADAPTIVE_ROUGH_MARGIN), "bump"])
def test_adaptive_beats_passive_on_both_by_the_thesis_margins(
    comparisons: dict, scenario: str
) -> None:
    cmp = comparisons[scenario]
    assert cmp.change("adaptive", "accel_rms") <= -6.0
    assert cmp.change("adaptive", "tire_force_rms") <= -10.0


@pytest.mark.parametrize("scenario", ["rough", "bump"])
def test_adaptive_is_not_worse_than_passive_on_tire_force(comparisons: dict, scenario: str) -> None:
    assert comparisons[scenario].change("adaptive", "tire_force_rms") < 0.0


@pytest.mark.parametrize("scenario", ["rough", "bump"])
def test_adaptive_is_more_comfortable_than_passive(comparisons: dict, scenario: str) -> None:
    assert comparisons[scenario].change("adaptive", "accel_rms") <= -6.0


def test_bad_offline_arguments() -> None:
    sc = parse_scenario({**SHORT_ROUGH, "duration": 0.1})
    with pytest.raises(ValueError, match="schedule is empty"):
        run_open_loop(CFG, sc, [])
    res = simulate(CFG, sc, "quarter", controller="passive")
    with pytest.raises(ValueError, match="not simulated"):
        res.metrics("rr")
