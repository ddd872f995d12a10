"""One control cycle per corner and per vehicle: wiring, Eq 5.1 feed, map swap, reset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semiactive.config import Config, ControllerConfig, builtin_config_path, load_config
from semiactive.control.controllers import Adaptive
from semiactive.control.damper_map import DamperMap
from semiactive.control.estimator import BodyRateDifferentiator, corner_accelerations
from semiactive.control.pipeline import CornerPipeline, VehicleController
from semiactive.damper_file import default_damper_map

DMAP = default_damper_map()
CFG = load_config(builtin_config_path())
CORNER = CFG.vehicle.corner("fl")
DT = 1e-3


def _with_controller(**kw: object) -> Config:
    return CFG.model_copy(update={"controller": ControllerConfig(**kw)})


def _inputs(n: int, seed: int = 0) -> list[tuple[float, float, float, list[float]]]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = k * DT
        heave = 3.0 * math.sin(2 * math.pi * 1.3 * t) + float(rng.normal(0, 0.5))
        roll = 0.05 * math.sin(2 * math.pi * 0.8 * t)
        pitch = 0.03 * math.cos(2 * math.pi * 1.1 * t)
        travel = [0.02 * math.sin(2 * math.pi * (1.5 + 2 * c) * t + c) for c in range(4)]
        out.append((heave, roll, pitch, travel))
    return out


def test_passive_pipeline_commands_the_passive_current() -> None:
    p = CornerPipeline(CORNER, ControllerConfig(kind="passive", passive_current=2.0), DMAP, DT)
    r = p.step(0.3, 0.01, 0.0)
    assert r.current == 2.0 and math.isnan(r.force_demand)
    assert (r.alpha_f, r.alpha_s, r.alpha) == (0.0, 0.0, 0.0)


def test_current_command_is_clipped_to_the_map() -> None:
    p = CornerPipeline(
        CORNER, ControllerConfig(kind="constant_current", constant_current=9.0), DMAP, DT
    )
    assert p.step(0.0, 0.0, 0.0).current == DMAP.i_max


def test_force_pipeline_goes_through_the_inverse_map() -> None:
    p = CornerPipeline(CORNER, ControllerConfig(kind="adaptive"), DMAP, DT)
    for k, (heave, _, _, travel) in enumerate(_inputs(500)):
        r = p.step(heave, travel[0], k * DT)
        ctl = p.controller
        assert isinstance(ctl, Adaptive) and ctl.velocity_lead > 0.0
        # evaluated at the predicted rattle velocity (velocity_lead), passivity at the estimate
        v_map = r.state.rattle_velocity + ctl.velocity_lead * r.state.rattle_accel
        assert r.current == DMAP.current_for(v_map, r.force_demand)
        assert 0.0 <= r.current <= DMAP.i_max
        assert r.force_demand * r.state.rattle_velocity <= 0.0
        assert (r.alpha_f, r.alpha_s, r.alpha) == (ctl.alpha_f, ctl.alpha_s, ctl.alpha)


def test_vehicle_feeds_each_corner_eq_5_1() -> None:
    vc = VehicleController(CFG, DMAP)
    assert vc.dt == pytest.approx(1.0 / CFG.controller.rate_hz)
    rates = BodyRateDifferentiator(CFG.controller.estimator.lowpass_hz, vc.dt)
    ref = [CornerPipeline(c, CFG.controller, DMAP, vc.dt) for c in CFG.vehicle.corner_list()]
    for k, (heave, roll, pitch, travel) in enumerate(_inputs(300)):
        got = vc.step(heave, roll, pitch, travel, k * DT)
        ra, pa = rates.update(roll, pitch)
        accels = corner_accelerations(heave, ra, pa, CFG.vehicle.corner_list())
        want = [p.step(a, tr, k * DT) for p, a, tr in zip(ref, accels, travel, strict=True)]
        assert got == want


def test_pure_heave_gives_four_equal_corners() -> None:
    vc = VehicleController(CFG, DMAP)
    for k in range(200):
        out = vc.step(math.sin(k * 0.05), 0.0, 0.0, [0.01 * math.sin(k * 0.03)] * 4, k * DT)
    assert all(r == out[0] for r in out)


def test_set_damper_map_swaps_for_all_corners() -> None:
    stiff = DamperMap(DMAP.velocity_grid, DMAP.current_grid, 2.0 * DMAP.force_table)
    a = VehicleController(_with_controller(kind="rakheja_sankar"), DMAP)
    b = VehicleController(_with_controller(kind="rakheja_sankar"), DMAP)
    b.set_damper_map(stiff)
    assert b.damper_map is stiff
    differ = 0
    for k, (heave, roll, pitch, travel) in enumerate(_inputs(400)):
        ra = a.step(heave, roll, pitch, travel, k * DT)
        rb = b.step(heave, roll, pitch, travel, k * DT)
        for x, y in zip(ra, rb, strict=True):
            assert y.current == stiff.current_for(y.state.rattle_velocity, y.force_demand)
            differ += x.current != y.current
    assert differ > 0


def test_reset_starts_over() -> None:
    vc = VehicleController(CFG, DMAP)
    seq = _inputs(200)
    first = [vc.step(h, r, p, tr, k * DT) for k, (h, r, p, tr) in enumerate(seq)]
    vc.reset()
    again = [vc.step(h, r, p, tr, k * DT) for k, (h, r, p, tr) in enumerate(seq)]
    assert first == again


def test_travel_must_have_four_corners() -> None:
    vc = VehicleController(CFG, DMAP)
    with pytest.raises(ValueError):
        vc.step(0.0, 0.0, 0.0, [0.0, 0.0, 0.0], 0.0)
