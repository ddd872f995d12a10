"""PNG figures of sweeps and Pareto fronts, laid out like thesis Fig 3.6-3.9 and 3.13-3.16.

Uses matplotlib's Agg backend (no display needed); every function writes one file and returns
its path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from semiactive.analysis.pareto import ParetoFront
from semiactive.analysis.struts import STRUTS
from semiactive.analysis.sweep import SweepResult
from semiactive.atomic import save_figure

_LABEL = {
    "comfort": r"$a_{comf,RMS}$ [m/s$^2$]",
    "tire": r"$F_{tire,RMS}$ [N]",
}
_UNITS = {"dp": "N s/m", "bp": "kg", "k2": "N/m", "R": "ohm", "C": "F"}
# One look per strut in every panel; identical optima (Y2 = Y4 for comfort) stay visible.
_MARKERS = ("o", "s", "^", "v", "D", "P", "X")
_LINES = ("-", "--", "-.", ":", "-", "--", "-.")


def _style(strut: str) -> dict[str, Any]:
    names = list(STRUTS)
    k = names.index(strut) if strut in names else len(names)
    return {
        "color": f"C{k % 10}",
        "marker": _MARKERS[k % len(_MARKERS)],
        "linestyle": _LINES[k % len(_LINES)],
        "markerfacecolor": "none" if k % 2 else None,
        "label": strut,
    }


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_sweep(result: SweepResult, objective: str, path: Path) -> Path:
    """Optimal cost and % improvement over Y1 against kp (Fig 3.6 / 3.7 / 3.13 / 3.14)."""
    plt = _pyplot()
    struts = [s for (s, o) in result.optima if o == objective]
    has_ref = "Y1" in struts
    fig, axes = plt.subplots(1, 2 if has_ref else 1, figsize=(11 if has_ref else 6, 4.2))
    ax_cost = axes[0] if has_ref else axes
    kp_kn = [k / 1000.0 for k in result.kps]
    for s in struts:
        ax_cost.plot(kp_kn, [o.value for o in result.optima[(s, objective)]], **_style(s))
    ax_cost.set_xlabel("kp [kN/m]")
    ax_cost.set_ylabel(_LABEL[objective])
    ax_cost.set_title(f"Optimal cost, optimised for {objective}")
    ax_cost.grid(True, alpha=0.3)
    ax_cost.legend()
    if has_ref:
        ax = axes[1]
        for s in struts:
            if s != "Y1":
                ax.plot(kp_kn, result.improvement(s, objective), **_style(s))
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("kp [kN/m]")
        ax.set_ylabel("% improvement over Y1")
        ax.set_title("Improvement over spring | damper")
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def plot_sweep_parameters(result: SweepResult, objective: str, path: Path) -> Path:
    """Optimal parameter values against kp, one panel per parameter (Fig 3.8)."""
    plt = _pyplot()
    struts = [s for (s, o) in result.optima if o == objective]
    names: list[str] = []
    for s in struts:
        for n in result.optima[(s, objective)][0].names:
            if n not in names:
                names.append(n)
    fig, axes = plt.subplots(1, len(names), figsize=(4.5 * len(names), 4.0), squeeze=False)
    kp_kn = [k / 1000.0 for k in result.kps]
    for ax, name in zip(axes[0], names, strict=True):
        for s in struts:
            row = result.optima[(s, objective)]
            if name in row[0].names:
                ax.semilogy(kp_kn, [o.parameters()[name] for o in row], **_style(s))
        ax.set_xlabel("kp [kN/m]")
        ax.set_ylabel(f"optimal {name} [{_UNITS.get(name, '')}]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle(f"Optimal parameters, optimised for {objective}")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def plot_pareto(fronts: Sequence[ParetoFront], path: Path) -> Path:
    """Comfort vs tire-force fronts of several struts at one kp (Fig 3.9 / 3.15 / 3.16)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    for fr in fronts:
        ax.plot([p.comfort for p in fr.points], [p.tire for p in fr.points], **_style(fr.strut))
    kps = sorted({fr.kp for fr in fronts})
    ax.set_xlabel(_LABEL["comfort"])
    ax.set_ylabel(_LABEL["tire"])
    ax.set_title("Pareto fronts, kp = " + ", ".join(f"{k:g}" for k in kps) + " N/m")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path
