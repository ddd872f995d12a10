"""Estimator error against the simulated truth: fig45 (Fig 4.5 filters) vs kalman.

    .venv/bin/python bench/estimator_error.py [--scenario rough] [--controller adaptive]
        [--seeds 1 2 3] [--ideal] [--vehicle quarter|full] [--json]

Runs ``semiactive.hil_sim.simulate`` (quarter car, shipped config, default sensors unless
``--ideal``) once per estimator and seed, and prints over the class C half of the rough road
(t >= 20 s; whole metrics window for another scenario) the RMS of the estimation error of the
dynamic tire force and of the rattle velocity as % of the true RMS, and their correlation.
Both estimators run in the same closed loop (the controller uses the estimator under test).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from scipy.signal import butter, sosfiltfilt

from semiactive.config import builtin_config_path, load_config
from semiactive.hil_sim.scenario import load_scenario
from semiactive.hil_sim.sensors import SensorConfig
from semiactive.hil_sim.simulate import simulate, with_controller

BAND_HZ = 25.0


def errors(
    scenario: str, controller: str, kind: str, seed: int, ideal: bool, vehicle: str = "quarter"
) -> dict[str, float]:
    base = load_config(builtin_config_path())
    est = base.controller.estimator.model_copy(update={"kind": kind})
    cfg = with_controller(base, controller, estimator=est)
    sc = load_scenario(scenario).model_copy(update={"seed": seed})
    res = simulate(cfg, sc, vehicle, sensor_config=SensorConfig.ideal() if ideal else None)  # type: ignore[arg-type]
    i0 = round((20.0 if sc.name == "rough" else sc.metrics_window()[0]) / res.dt)
    true_all = res.corner("tire_force")
    est_all = res.corner("tire_force_estimate")
    true_f, est_f = true_all[i0:], est_all[i0:]
    rms = float(np.sqrt(np.mean(true_f**2)))
    err = float(np.sqrt(np.mean((est_f - true_f) ** 2)))
    # the band the damper can act in (coil corner 16 Hz, wheel hop 11 Hz): both signals
    # through the same zero-phase 4th-order 25 Hz low-pass, so only in-band errors count
    sos = butter(4, BAND_HZ, fs=res.fs, output="sos")
    lt, le = sosfiltfilt(sos, true_all)[i0:], sosfiltfilt(sos, est_all)[i0:]
    # what a perfect measurement one cycle late would score (the causality floor)
    late = float(np.sqrt(np.mean((true_all[i0 - 1 : -1] - true_f) ** 2)))
    return {
        "tire_force_rms": rms,
        "tire_force_error_pct": 100.0 * err / rms,
        "tire_force_corr": float(np.corrcoef(true_f, est_f)[0, 1]),
        "inband_error_pct": 100.0 * float(np.sqrt(np.mean((le - lt) ** 2) / np.mean(lt**2))),
        "inband_corr": float(np.corrcoef(lt, le)[0, 1]),
        "one_cycle_late_pct": 100.0 * late / rms,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="rough")
    ap.add_argument("--controller", default="adaptive")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--ideal", action="store_true", help="ideal sensors (no noise, bias)")
    ap.add_argument("--vehicle", default="quarter", choices=("quarter", "full"))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    out: dict[str, list[dict[str, float]]] = {}
    for kind in ("fig45", "kalman"):
        out[kind] = [errors(a.scenario, a.controller, kind, s, a.ideal, a.vehicle) for s in a.seeds]
    if a.json:
        print(json.dumps(out, indent=1))
        return
    print(
        f"{a.scenario}, {a.controller}, {a.vehicle} car (fl), seeds {a.seeds}, "
        f"{'ideal' if a.ideal else 'default'} sensors"
    )
    print(
        "estimator | tire-force error [% of true RMS] | correlation | "
        f"in-band (<= {BAND_HZ:g} Hz) error [%] | in-band correlation"
    )
    for kind, rows in out.items():
        e = [r["tire_force_error_pct"] for r in rows]
        c = [r["tire_force_corr"] for r in rows]
        ib = [r["inband_error_pct"] for r in rows]
        ic = [r["inband_corr"] for r in rows]
        print(
            f"{kind} | {np.mean(e):.1f} ({min(e):.1f}-{max(e):.1f}) | {np.mean(c):.3f} | "
            f"{np.mean(ib):.1f} ({min(ib):.1f}-{max(ib):.1f}) | {np.mean(ic):.3f}"
        )
    late = [r["one_cycle_late_pct"] for rows in out.values() for r in rows]
    print(f"floor: the true tire force one cycle (1 ms) late is {np.mean(late):.1f} % off")


if __name__ == "__main__":
    main()
