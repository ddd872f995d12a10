"""Network algebra (Eq 2.18), the strut catalogue (Eq 3.18-3.22) and the motor strut (Eq 3.28)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from semiactive.analysis.network import (
    THESIS_MOTOR,
    Damper,
    Inerter,
    ShuntedMotor,
    Spring,
    capacitor,
    inductor,
    parallel,
    resistor,
    series,
)
from semiactive.analysis.struts import STRUTS, strut
from semiactive.errors import UserError

S = 2j * np.pi * np.geomspace(0.01, 100.0, 7)
positive = st.floats(min_value=1e-2, max_value=1e6, allow_nan=False)


@given(positive, positive, positive)
def test_parallel_adds_and_series_adds_reciprocals(k: float, d: float, b: float) -> None:
    ya, yb, yc = k / S, d + 0 * S, b * S
    assert np.allclose((Spring(k) | Damper(d) | Inerter(b)).admittance(S), ya + yb + yc)
    assert np.allclose(
        (Spring(k) + Damper(d) + Inerter(b)).admittance(S), 1 / (1 / ya + 1 / yb + 1 / yc)
    )
    assert np.allclose(parallel([Spring(k), Damper(d)]).admittance(S), ya + yb)
    assert np.allclose(series([Spring(k), Damper(d)]).admittance(S), 1 / (1 / ya + 1 / yb))


def test_thesis_admittances() -> None:
    kp, dp, bp, k2 = 4e4, 1100.0, 300.0, 2e5
    s = S
    expected = {
        "Y1": kp / s + dp,
        "Y2": kp / s + dp + bp * s,
        "Y3": kp / s + 1 / (1 / dp + 1 / (bp * s)),
        "Y4": kp / s + 1 / (s / k2 + 1 / (bp * s + dp)),
        "Y5": kp / s + 1 / (s / k2 + 1 / dp + 1 / (bp * s)),
    }
    values = {"Y1": [dp], "Y2": [dp, bp], "Y3": [dp, bp], "Y4": [dp, bp, k2], "Y5": [dp, bp, k2]}
    for name, y in expected.items():
        assert np.allclose(STRUTS[name].build(kp, values[name]).admittance(s), y), name


def test_rigid_second_spring_turns_y4_into_y2_and_y5_into_y3() -> None:
    kp, dp, bp = 4e4, 900.0, 12.0
    y2 = STRUTS["Y2"].build(kp, [dp, bp]).admittance(S)
    y4 = STRUTS["Y4"].build(kp, [dp, bp, 1e14]).admittance(S)
    assert np.allclose(y4, y2, rtol=1e-6)
    y3 = STRUTS["Y3"].build(kp, [dp, bp]).admittance(S)
    y5 = STRUTS["Y5"].build(kp, [dp, bp, 1e14]).admittance(S)
    assert np.allclose(y5, y3, rtol=1e-6)


def test_electrical_elements_follow_force_current_analogy() -> None:
    r, c, ell = 2.0, 0.05, 0.3
    assert np.allclose(resistor(r).admittance(S), 1 / r)
    assert np.allclose(capacitor(c).admittance(S), c * S)
    assert np.allclose(inductor(ell).admittance(S), 1 / (ell * S))


@pytest.mark.parametrize("name", ["YS1", "YS2"])
def test_mechatronic_strut_is_eq_3_28(name: str) -> None:
    kp, r, c = 4e4, 1.5, 0.08
    m = THESIS_MOTOR
    z = r / (r * c * S + 1) if name == "YS1" else r + 1 / (c * S)  # Eq 3.29 / 3.30
    ratio = (2 * math.pi / m.lead) ** 2
    y = kp / S + ratio * (
        m.rotor_inertia * S
        + m.viscous_damping
        + m.torque_constant * m.back_emf_constant / (m.resistance + m.inductance * S + z)
    )
    assert np.allclose(STRUTS[name].build(kp, [r, c]).admittance(S), y)


def test_motor_constants_are_table_3_3() -> None:
    m = THESIS_MOTOR
    assert (m.rotor_inertia, m.torque_constant, m.back_emf_constant) == (1.515e-4, 0.214, 0.214)
    assert (m.inductance, m.resistance, m.viscous_damping, m.lead) == (
        4.58e-4,
        1.06,
        1.012e-4,
        0.02,
    )
    # the rotor is a ~15 kg inerter seen at the strut: (2 pi / l)^2 Jm
    assert m.ratio_sq * m.rotor_inertia == pytest.approx(14.95, rel=1e-3)


def test_shorted_motor_is_a_damper_plus_inerter_at_low_frequency() -> None:
    s = 2j * np.pi * np.array([1e-3])
    m = THESIS_MOTOR
    y = ShuntedMotor(resistor(1e-9)).admittance(s)
    d = m.ratio_sq * (m.viscous_damping + m.torque_constant * m.back_emf_constant / m.resistance)
    assert y.real[0] == pytest.approx(d, rel=1e-6)


def test_strut_lookup_is_case_insensitive_and_errors_list_choices() -> None:
    assert strut(" ys1 ").name == "YS1"
    with pytest.raises(UserError, match=r"unknown strut 'Y7'.*Y1, Y2, Y3, Y4, Y5, YS1, YS2"):
        strut("Y7")


def test_build_checks_parameter_count() -> None:
    with pytest.raises(ValueError, match="takes 2 parameters"):
        STRUTS["Y2"].build(4e4, [1000.0])


def test_describe() -> None:
    assert (Spring(4e4) | Damper(1080)).describe() == "(k(4e+04) | d(1080))"
    assert "motor" in STRUTS["YS2"].build(4e4, [1.0, 0.1]).describe()
