"""Figures of a damper map: thesis Fig 5.5 (Fd(v) per current), 5.6 (3-D map), 5.7 (inverse).

Matplotlib with the Agg backend (no display needed); every PNG is written atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from semiactive.atomic import OutputError, save_figure
from semiactive.calibration.compare import MapDiff
from semiactive.control.damper_map import DamperMap


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    save_figure(fig, path, dpi=120)
    _pyplot().close(fig)
    return path


def _covered(dmap: DamperMap) -> dict[str, list[float]]:
    """Per-current covered velocity range from the file's fit_quality, if recorded."""
    per = dmap.fit_quality.get("velocity_range_per_current")
    if not isinstance(per, dict):
        return {}
    return {str(k): list(v) for k, v in per.items() if isinstance(v, list) and len(v) == 2}


def current_key(current: float) -> str:
    """How currents name the per-current entries of ``fit_quality`` (e.g. ``"1.26"``)."""
    return f"{current:g}"


def plot_characteristic(dmap: DamperMap, path: Path, title: str | None = None) -> Path:
    """Fig 5.5: damping force against suspension velocity, one curve per current.

    Outside the velocity range the extrema covered at that current (``fit_quality``) the curve is
    dashed: there it is the fit's extrapolation, not data.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    v = dmap.velocity_grid
    cmap = plt.get_cmap("viridis")
    covered = _covered(dmap)
    n = len(dmap.current_grid)
    for k, c in enumerate(dmap.current_grid):
        color = cmap(k / max(1, n - 1))
        f = dmap.force_table[k]
        rng = covered.get(current_key(float(c)))
        if rng is None:
            ax.plot(v, f, color=color, label=f"{c:.2f} A")
            continue
        inside = (v >= rng[0] - 1e-9) & (v <= rng[1] + 1e-9)
        # the dashed part starts at the last point inside, so the two parts join
        outside = ~inside | np.convolve(~inside, [True, True, True], mode="same")
        ax.plot(v, np.where(inside, f, np.nan), color=color, label=f"{c:.2f} A")
        ax.plot(v, np.where(outside, f, np.nan), color=color, ls="--", lw=0.8)
    ax.axhline(0, color="0.6", lw=0.5)
    ax.axvline(0, color="0.6", lw=0.5)
    ax.set_xlabel("Suspension speed [m/s]")
    ax.set_ylabel("Damping force [N]")
    ax.set_title(title or "MR damper characteristic (Fig 5.5)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_surface(dmap: DamperMap, path: Path) -> Path:
    """Fig 5.6: the map as a 3-D surface over velocity and current."""
    plt = _pyplot()
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    vv, ii = np.meshgrid(dmap.velocity_grid, dmap.current_grid)
    ax.plot_surface(vv, ii, dmap.force_table, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel("Suspension speed [m/s]")
    ax.set_ylabel("Current [A]")
    ax.set_zlabel("Damping force [N]")
    ax.set_title("MR damper characteristic as a 3-D map (Fig 5.6)")
    return _save(fig, path)


def inverse_grid(dmap: DamperMap, n: int = 61) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity and force grids and the inverse map's current on them (for Fig 5.7)."""
    v = np.linspace(float(dmap.velocity_grid[0]), float(dmap.velocity_grid[-1]), n)
    fmax = float(np.max(np.abs(dmap.force_table))) * 1.1
    f = np.linspace(-fmax, fmax, n)
    cur = np.array([[dmap.current_for(float(vi), float(fi)) for vi in v] for fi in f])
    vv, ff = np.meshgrid(v, f)
    return vv, ff, cur


def plot_inverse(dmap: DamperMap, path: Path) -> Path:
    """Fig 5.7: the current the inverse map gives for a velocity and a force demand."""
    plt = _pyplot()
    vv, ff, cur = inverse_grid(dmap)
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(vv, ff, cur, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel("Suspension speed [m/s]")
    ax.set_ylabel("Damping force [N]")
    ax.set_zlabel("Current [A]")
    ax.set_title("Inverse mapping (Fig 5.7)")
    return _save(fig, path)


def plot_all(dmap: DamperMap, out_dir: Path) -> list[Path]:
    """Fig 5.5, 5.6 and 5.7 of ``dmap`` as PNG files in ``out_dir`` (created if missing)."""
    _ensure_dir(out_dir)
    return [
        plot_characteristic(dmap, out_dir / "fig5_5_characteristic.png"),
        plot_surface(dmap, out_dir / "fig5_6_surface.png"),
        plot_inverse(dmap, out_dir / "fig5_7_inverse.png"),
    ]


def plot_diff(d: MapDiff, name_a: str, name_b: str, out_dir: Path) -> Path:
    """Both maps' curves (A solid, B dashed) and their difference per current."""
    _ensure_dir(out_dir)
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5))
    cmap = plt.get_cmap("viridis")
    n = len(d.currents)
    for k, c in enumerate(d.currents):
        color = cmap(k / max(1, n - 1))
        ax1.plot(d.velocity, d.force_a[k], color=color, label=f"{c:.2f} A")
        ax1.plot(d.velocity, d.force_b[k], color=color, ls="--")
        ax2.plot(d.velocity, d.force_b[k] - d.force_a[k], color=color, label=f"{c:.2f} A")
    ax1.set_title(f"A (solid) {Path(name_a).name}, B (dashed) {Path(name_b).name}")
    ax1.set_xlabel("Suspension speed [m/s]")
    ax1.set_ylabel("Damping force [N]")
    ax2.set_title("B - A")
    ax2.set_xlabel("Suspension speed [m/s]")
    ax2.set_ylabel("Force difference [N]")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    ax2.legend(fontsize=7, ncol=2)
    return _save(fig, out_dir / "diff.png")


def _ensure_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out_dir}: cannot create output directory: {exc.strerror}") from None
