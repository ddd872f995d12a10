"""Controller variants side by side on the quarter car (rough and bump, several seeds).

    .venv/bin/python bench/controller_compare.py [--seeds 1 2 3] [--scenarios rough bump]
        [--variants NAME ...] [--damper VARIANT] [--json]

Every variant is the shipped config (config/sts.yaml) with a few controller fields changed
(see VARIANTS); each runs ``semiactive.hil_sim.simulate`` on the quarter car with default
sensors, and the table gives the mean over the seeds (min-max in brackets for tire force) of
RMS sprung acceleration, Wk-weighted RMS acceleration and RMS dynamic tire force over the
scenario's metrics window, plus the maximum travel [mm].
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from semiactive.config import Config, builtin_config_path, load_config
from semiactive.control.damper_model import DEFAULT_DAMPER_VARIANT, damper_variant
from semiactive.hil_sim.scenario import load_scenario
from semiactive.hil_sim.simulate import simulate

LITERAL = {"handling_lead": 0.0, "velocity_lead": 0.0}
KALMAN = {"kind": "kalman"}

VARIANTS: dict[str, dict[str, Any]] = {
    "constant 1.35 A": {"kind": "constant_current", "constant_current": 1.35},
    "linear 2500": {"kind": "linear", "linear_damping": 2500.0},
    "adaptive shipped (fig45, leads 40 ms)": {},
    "adaptive literal (fig45, leads 0)": {"adaptive": LITERAL},
    "adaptive kalman, leads 0": {"adaptive": LITERAL, "estimator": KALMAN},
    "adaptive kalman, leads 0, coil inverse": {
        "adaptive": LITERAL,
        "estimator": KALMAN,
        "coil_compensation": "inverse",
    },
    "adaptive kalman, leads 40 ms": {"estimator": KALMAN},
    "adaptive kalman, leads 40 ms, coil inverse": {
        "estimator": KALMAN,
        "coil_compensation": "inverse",
    },
    "adaptive solved, kalman": {
        "adaptive": {**LITERAL, "loop": "solved"},
        "estimator": KALMAN,
    },
    "adaptive solved, kalman, coil inverse": {
        "adaptive": {**LITERAL, "loop": "solved"},
        "estimator": KALMAN,
        "coil_compensation": "inverse",
    },
    "adaptive solved, kalman, horizon 11 ms": {
        "adaptive": {**LITERAL, "loop": "solved", "tire_horizon": 0.011},
        "estimator": KALMAN,
    },
    "adaptive solved, kalman, coil inverse, horizon 2 ms": {
        "adaptive": {**LITERAL, "loop": "solved", "tire_horizon": 0.002},
        "estimator": KALMAN,
        "coil_compensation": "inverse",
    },
    "adaptive solved, fig45": {"adaptive": {**LITERAL, "loop": "solved"}},
    "skyhook": {"kind": "skyhook"},
    "groundhook": {"kind": "groundhook"},
    "skyhook_groundhook": {"kind": "skyhook_groundhook"},
    "skyhook_groundhook, kalman": {"kind": "skyhook_groundhook", "estimator": KALMAN},
    "skyhook_add": {"kind": "skyhook_add"},
    "skyhook_add, kalman": {"kind": "skyhook_add", "estimator": KALMAN},
    "lqr, kalman": {"kind": "lqr"},  # lqr always runs on the Kalman estimator
    "lqr, kalman, coil inverse": {
        "kind": "lqr",
        "estimator": KALMAN,
        "coil_compensation": "inverse",
    },
}


def variant_config(base: Config, changes: dict[str, Any]) -> Config:
    ctl = base.controller
    update: dict[str, Any] = {}
    for key, value in changes.items():
        if isinstance(value, dict):
            update[key] = getattr(ctl, key).model_copy(update=value)
        else:
            update[key] = value
    return base.model_copy(update={"controller": ctl.model_copy(update=update)})


def run(
    name: str, scenario: str, seed: int, damper: str = DEFAULT_DAMPER_VARIANT
) -> dict[str, float]:
    cfg = variant_config(load_config(builtin_config_path()), VARIANTS[name])
    sc = load_scenario(scenario).model_copy(update={"seed": seed})
    dv = damper_variant(damper)
    res = simulate(cfg, sc, "quarter", damper=dv.characteristic(), damper_map=dv.nominal_map())
    m = res.metrics()
    return {
        "accel_rms": m.accel_rms,
        "accel_wk_rms": m.accel_wk_rms,
        "tire_force_rms": m.tire_force_rms,
        "travel_max_mm": 1000.0 * m.travel_max,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--scenarios", nargs="+", default=["rough", "bump"])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--damper", default=DEFAULT_DAMPER_VARIANT, help="damper variant (plant+map)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    for sc in a.scenarios:
        for name in a.variants:
            runs = [run(name, sc, s, a.damper) for s in a.seeds]
            row: dict[str, Any] = {"scenario": sc, "variant": name}
            for key in runs[0]:
                vals = [r[key] for r in runs]
                row[key] = float(np.mean(vals))
                row[key + "_min"], row[key + "_max"] = min(vals), max(vals)
            rows.append(row)
    if a.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"quarter car, damper {a.damper}, seeds {a.seeds}, mean over seeds")
    print(
        "| scenario | variant | accel RMS | Wk accel RMS | tire force RMS [N] | max travel [mm] |"
    )
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['scenario']} | {r['variant']} | {r['accel_rms']:.3f} | {r['accel_wk_rms']:.3f}"
            f" | {r['tire_force_rms']:.0f} ({r['tire_force_rms_min']:.0f}-"
            f"{r['tire_force_rms_max']:.0f}) | {r['travel_max_mm']:.0f} |"
        )


if __name__ == "__main__":
    main()
