"""Alpha adaptation (section 4.4.1) against thesis Fig 4.9d and Fig 4.10c.

    .venv/bin/python bench/alpha_adaptation.py [--estimator fig45 kalman] [--slow-gain G ...]
        [--tau-f T ...] [--rms-window T] [--seeds 1 2 3]

Quarter car, shipped config (adaptive law) with the given estimator and constants. Rough road
(class A 20 s then C 20 s, Fig 4.9d): alpha_s at 20, 30 and 40 s and the first time it reaches
0.99; bump (Fig 4.10c): the peak of alpha_f and of |Ftire|/Fstat (true and estimated). Also the
ride figures, so a constant is never chosen without seeing what it does to them.
"""

from __future__ import annotations

import argparse

import numpy as np

from semiactive.config import builtin_config_path, load_config
from semiactive.hil_sim.scenario import load_scenario
from semiactive.hil_sim.simulate import simulate


def run(estimator: str, slow_gain: float, tau_f: float, window: float, seed: int) -> str:
    base = load_config(builtin_config_path())
    ctl = base.controller
    ad = ctl.adaptive.model_copy(
        update={"slow_gain": slow_gain, "tau_f": tau_f, "rms_window": window}
    )
    est = ctl.estimator.model_copy(update={"kind": estimator})
    cfg = base.model_copy(
        update={"controller": ctl.model_copy(update={"adaptive": ad, "estimator": est})}
    )
    rough = simulate(cfg, load_scenario("rough").model_copy(update={"seed": seed}), "quarter")
    a_s = rough.corner("alpha_s")
    t = rough.t
    at = [float(a_s[np.searchsorted(t, x) - 1]) for x in (20.0, 30.0, 40.0)]
    hit = np.nonzero(a_s >= 0.99)[0]
    t99 = f"{t[hit[0]]:.1f} s" if hit.size else "never"
    bump = simulate(cfg, load_scenario("bump").model_copy(update={"seed": seed}), "quarter")
    fstat = float(bump.static_tire_force[0])
    mr, mb = rough.metrics(), bump.metrics()
    return (
        f"| {estimator} | {slow_gain:g} | {tau_f * 1000:g} | {window:g} | {seed} | "
        f"{at[0]:.2f} / {at[1]:.2f} / {at[2]:.2f} | {t99} | "
        f"{bump.corner('alpha_f').max():.2f} | "
        f"{np.abs(bump.corner('tire_force')).max() / fstat:.2f} / "
        f"{np.abs(bump.corner('tire_force_estimate')).max() / fstat:.2f} | "
        f"{mr.accel_wk_rms:.3f} / {mr.tire_force_rms:.0f} | "
        f"{mb.accel_wk_rms:.3f} / {mb.tire_force_rms:.0f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--estimator", nargs="+", default=["fig45", "kalman"])
    ap.add_argument("--slow-gain", type=float, nargs="+", default=[5.0])
    ap.add_argument("--tau-f", type=float, nargs="+", default=[0.05])
    ap.add_argument("--rms-window", type=float, default=0.5)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    a = ap.parse_args()
    print(
        "| estimator | slow_gain [1/s] | tau_f [ms] | T [s] | seed | alpha_s at 20/30/40 s | "
        "alpha_s >= 0.99 at | bump alpha_f peak | bump peak |Ftire|/Fstat true / est | "
        "rough Wk / tire [N] | bump Wk / tire [N] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for e in a.estimator:
        for g in a.slow_gain:
            for tf in a.tau_f:
                for s in a.seeds:
                    print(run(e, g, tf, a.rms_window, s), flush=True)


if __name__ == "__main__":
    main()
