"""Named damper variants: each one against thesis 5.3 (the table of docs/hil_sim.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semiactive.control.damper_model import (
    DAMPER_VARIANTS,
    DEFAULT_DAMPER_VARIANT,
    FIG_5_5_CURRENTS,
    THESIS_RANGES,
    HystereticMRDamper,
    MRDamperCharacteristic,
    MRDamperParameters,
    ThesisRange,
    damper_variant,
    default_current_grid,
    default_velocity_grid,
    thesis_misfits,
)
from semiactive.damper_file import default_damper_map

FITTING = [name for name, v in DAMPER_VARIANTS.items() if v.fits_thesis]

# (variant, velocity [m/s], current [A], rebound force [N], compression force [N]): the values
# docs/hil_sim.md documents, so the table there cannot drift from the model
DOCUMENTED = [
    ("thesis", 1.0, 0.0, 370, 370),
    ("thesis", 1.0, 1.26, 950, 950),
    ("thesis", 1.0, 1.68, 1418, 1418),
    ("thesis", 1.0, 2.0, 1789, 1789),
    ("thesis", 1.0, 2.52, 2267, 2267),
    ("thesis", 1.0, 3.36, 2603, 2603),
    ("thesis", 1.0, 4.2, 2700, 2700),
    ("thesis", 1.5, 4.2, 3000, 3000),
    ("thesis", 0.1, 4.2, 1841, 1841),
    ("thesis_asym", 1.0, 1.26, 1027, 873),
    ("thesis_asym", 1.0, 3.36, 2814, 2392),
    ("thesis_asym", 1.5, 4.2, 3243, 2757),
    ("first", 1.0, 1.26, 1490, 1267),
    ("first", 1.5, 4.2, 3545, 3013),
]


def test_interface_and_default() -> None:
    assert DEFAULT_DAMPER_VARIANT == "thesis"
    assert {"thesis", "first"} <= set(DAMPER_VARIANTS)
    assert len(FITTING) >= 2  # issue 11: at least two variants within the thesis ranges
    v = damper_variant("thesis")
    a, b = v.characteristic(), v.characteristic()
    assert a is not b  # a new instance each call (a stateful damper must not be shared)
    assert v.nominal_map().source == "variant:thesis"
    with pytest.raises(ValueError, match=r"unknown damper variant 'nope' \(known: thesis, "):
        damper_variant("nope")


@pytest.mark.parametrize("name", FITTING)
def test_fitting_variants_meet_every_thesis_statement(name: str) -> None:
    assert thesis_misfits(damper_variant(name).backbone()) == []


@pytest.mark.parametrize(("name", "v", "i", "rebound", "compression"), DOCUMENTED)
def test_documented_forces(name: str, v: float, i: float, rebound: int, compression: int) -> None:
    d = damper_variant(name).backbone()
    assert -d.force(v, i) == pytest.approx(rebound, abs=0.5)
    assert d.force(-v, i) == pytest.approx(compression, abs=0.5)


class _Scaled:
    def __init__(self, scale: float) -> None:
        self.base = damper_variant("thesis").characteristic()
        self.scale = scale

    def force(self, v: float, i: float) -> float:
        return self.scale * self.base.force(v, i)


@pytest.mark.parametrize("r", THESIS_RANGES, ids=lambda r: r.source)
def test_each_range_is_checked(r: ThesisRange) -> None:
    # the thesis damper scaled past each documented bound is reported, naming the figure
    for scale in (0.5, 1.6):
        assert any(m.startswith(r.source) for m in thesis_misfits(_Scaled(scale))), scale


def test_non_fitting_variants_say_so() -> None:
    for name, v in DAMPER_VARIANTS.items():
        misfits = thesis_misfits(v.backbone())
        assert (misfits == []) == v.fits_thesis, (name, misfits)
    first = thesis_misfits(damper_variant("first").characteristic())
    assert any(m.startswith("Fig 5.4a") for m in first)
    assert any(m.startswith("Fig 5.5") for m in first)
    # the model shipped before (p = 4, i_sat = 1.6 A) fails Fig 5.4a and Fig 5.5 in rebound too
    sshape = MRDamperCharacteristic(
        MRDamperParameters(
            yield_force_span=2000.0,
            saturation_current=1.6,
            saturation_exponent=4.0,
            viscous_span=700.0,
            compression_ratio=0.85,
        )
    )
    assert {m.split(":")[0] for m in thesis_misfits(sshape)} == {"Fig 5.4a", "Fig 5.5"}


def test_qualitative_checks_catch_a_linear_or_active_damper() -> None:
    class Linear:
        def force(self, v: float, i: float) -> float:
            return -(300.0 + 700.0 * i) * v

    class Active:
        def force(self, v: float, i: float) -> float:
            return 1000.0 * v

    msgs = thesis_misfits(Linear())
    assert any("higher at low speed" in m or "not above 1 m/s" in m for m in msgs)
    assert any(m.startswith("passivity") for m in thesis_misfits(Active()))


@pytest.mark.parametrize("name", list(DAMPER_VARIANTS))
def test_passive_and_monotone_in_current(name: str) -> None:
    d = damper_variant(name).backbone()
    v = np.linspace(-1.5, 1.5, 121)
    i = np.linspace(0.0, 4.2, 85)
    table = d.force_array(v[None, :], i[:, None])
    assert np.all(table * v[None, :] <= 0.0)
    assert np.all(table[:, v == 0.0] == 0.0)
    mag = np.abs(table[:, v != 0.0])
    assert np.all(np.diff(mag, axis=0) > 0.0)
    for cur in FIG_5_5_CURRENTS:  # the force/velocity ratio falls with speed on every curve
        ratio = np.abs(d.force_array(v[v > 0], cur)) / v[v > 0]
        assert np.all(np.diff(ratio) < 0.0)


@pytest.mark.parametrize("name", list(DAMPER_VARIANTS))
def test_nominal_map_is_the_tabulated_characteristic(name: str) -> None:
    var = damper_variant(name)
    d, dmap = var.backbone(), var.nominal_map()
    assert list(dmap.velocity_grid) == default_velocity_grid()
    assert list(dmap.current_grid) == default_current_grid()
    for k, cur in enumerate(dmap.current_grid):
        for j, vel in enumerate(dmap.velocity_grid):
            assert dmap.force_table[k, j] == pytest.approx(d.force(vel, cur), abs=6e-4)


def test_builtin_default_is_the_default_variant() -> None:
    a = default_damper_map()
    b = damper_variant(DEFAULT_DAMPER_VARIANT).nominal_map()
    assert np.array_equal(a.velocity_grid, b.velocity_grid)
    assert np.array_equal(a.current_grid, b.current_grid)
    assert np.array_equal(a.force_table, b.force_table)
    assert a.provenance["parameters"]["saturation_exponent"] == 2.8


# --- the hysteretic variant ---------------------------------------------------------------


def _cycle(d: HystereticMRDamper, amplitude: float, freq: float, current: float) -> np.ndarray:
    """(v, F) over the third cycle of x = A sin(w t), stepping the state at 0.1 ms."""
    dt, w = 1e-4, 2 * math.pi * freq
    n = round(1.0 / freq / dt)
    rows = []
    for k in range(3 * n):
        v = amplitude * w * math.cos(w * k * dt)
        if k >= 2 * n:
            rows.append((v, d.force(v, current)))
        d.advance(dt, v, current)
    return np.array(rows)


def test_hysteretic_variant_is_stateful_and_its_map_is_the_backbone() -> None:
    var = damper_variant("thesis_hysteretic")
    a, b = var.characteristic(), var.characteristic()
    assert isinstance(a, HystereticMRDamper) and a is not b
    a.advance(0.01, 0.5, 2.0)
    assert a.z != b.z  # no shared state
    thesis = damper_variant("thesis")
    assert np.array_equal(var.nominal_map().force_table, thesis.nominal_map().force_table)
    assert var.fits_thesis and thesis_misfits(var.backbone()) == []
    with pytest.raises(ValueError, match="hysteresis_displacement"):
        HystereticMRDamper(var.backbone(), 0.0)


@pytest.mark.parametrize("v", [-1.2, -0.3, 0.05, 0.4, 1.5])
@pytest.mark.parametrize("current", [0.0, 1.26, 4.2])
def test_hysteretic_force_reaches_the_backbone_at_constant_velocity(
    v: float, current: float
) -> None:
    var = damper_variant("thesis_hysteretic")
    d = var.characteristic()
    assert isinstance(d, HystereticMRDamper)
    stroke = 0.0
    while stroke < 0.02:  # 20 x_h of stroke
        d.advance(1e-3, v, current)
        stroke += abs(v) * 1e-3
    assert d.force(v, current) == pytest.approx(var.backbone().force(v, current), rel=1e-8)


@pytest.mark.parametrize(("amplitude", "freq"), [(0.02, 1.5), (0.004, 11.0)])
def test_hysteretic_loop_has_area_and_dissipates(amplitude: float, freq: float) -> None:
    d = damper_variant("thesis_hysteretic").characteristic()
    assert isinstance(d, HystereticMRDamper)
    vf = _cycle(d, amplitude, freq, 2.0)
    v, f = vf[:, 0], vf[:, 1]
    area = 0.5 * abs(np.sum(v * np.roll(f, -1) - np.roll(v, -1) * f))  # shoelace, N m/s
    assert area > 0.05 * np.ptp(v) * np.ptp(f)  # a loop, not a curve
    dt = 1e-4
    assert np.sum(f * v) * dt < 0.0  # net energy taken out of the motion per cycle
    # the backbone traced on the same motion has no loop
    bb = damper_variant("thesis").backbone()
    fb = np.array([bb.force(x, 2.0) for x in v])
    assert 0.5 * abs(np.sum(v * np.roll(fb, -1) - np.roll(v, -1) * fb)) < 1e-6 * area
