"""``sim campaign report``: grouped means and spreads and plots from a campaign's Parquet table.

Rows are grouped by every spec column that varies within a job except the seed (scenario,
vehicle, damper, controller, setting, perturbation fields, ...): each group is the same run over
its seeds, reported as mean, sample standard deviation (ddof 1) and count of the ``ok`` runs;
failed runs are counted per job and listed by error. The plot of a job is the comfort/road-
holding plane of the thesis Pareto figures: Wk-weighted RMS sprung acceleration against RMS
dynamic tire force, one point per group with its seed spread, the points of a controller's
settings joined in setting order. Front jobs are also handed to the lead's front analysis
(:mod:`semiactive.hil_sim.front`: ``analyse``, ``format_front``, ``front_json``, ``plot_front``).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from semiactive.atomic import save_figure
from semiactive.campaign import store
from semiactive.campaign.task import STATUS_OK
from semiactive.errors import UserError

DEFAULT_METRICS = ("accel_wk_rms", "accel_rms", "tire_force_rms", "end_stop_time")
GROUP_COLUMNS = ("scenario", "vehicle", "damper", "controller", "setting", "config", "corner")
X_METRIC = "tire_force_rms"
Y_METRIC = "accel_wk_rms"


@dataclass
class Group:
    keys: dict[str, Any]
    n: int
    mean: dict[str, float]
    std: dict[str, float]


@dataclass
class JobReport:
    job: str
    kind: str
    runs: int
    ok: int
    failed: int
    varying: list[str]
    """group columns that vary within the job (the table's key columns)"""
    groups: list[Group]
    errors: dict[str, int] = field(default_factory=dict)
    front: list[Any] | None = None
    """a front job's FrontReports (semiactive.hil_sim.front.analyse)"""
    front_text: str = ""
    plots: list[Path] = field(default_factory=list)


@dataclass
class Report:
    root: Path
    metrics: list[str]
    jobs: list[JobReport]


def _group_columns(names: Sequence[str]) -> list[str]:
    return [c for c in names if c in GROUP_COLUMNS or c.startswith("perturbation_")]


def _std(values: list[float]) -> float:
    if len(values) < 2:
        return math.nan
    m = sum(values) / len(values)
    return math.sqrt(sum((v - m) ** 2 for v in values) / (len(values) - 1))


def _sort_key(keys: dict[str, Any]) -> tuple[Any, ...]:
    # None first, then numbers, then text, so settings sort numerically
    return tuple(
        (0, 0.0, "")
        if v is None
        else (1, float(v), "")
        if isinstance(v, int | float)
        else (2, 0.0, str(v))
        for v in keys.values()
    )


def _job_kind(rows: list[dict[str, Any]]) -> str:
    kinds = {str(r["job_kind"]) for r in rows if r.get("job_kind")}
    return kinds.pop() if len(kinds) == 1 else "simulate"


def build_report(
    root: Path, *, metrics: Sequence[str] | None = None, plot_dir: Path | None = None
) -> Report:
    """Read ``root``'s table and build the per-job tables (and plots into ``plot_dir``)."""
    table = store.read_table(root)
    names = table.column_names
    if metrics:
        unknown = [m for m in metrics if m not in names]
        if unknown:
            raise UserError(
                f"{root}: no metric column {', '.join(unknown)} (columns: {', '.join(names)})"
            )
        chosen = list(metrics)
    else:
        chosen = [m for m in DEFAULT_METRICS if m in names]
    rows = table.to_pylist()  # a report reads everything once; the table is small per row
    by_job: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_job.setdefault(r.get("job") or "", []).append(r)
    jobs = [_job_report(job, jrows, chosen, names) for job, jrows in by_job.items()]
    report = Report(root, chosen, jobs)
    if plot_dir is not None:
        write_plots(report, plot_dir)
    for jr in report.jobs:
        if jr.kind == "front":
            _front_analysis(jr, by_job[jr.job], plot_dir)
    return report


def _job_report(
    job: str, rows: list[dict[str, Any]], metrics: list[str], names: Sequence[str]
) -> JobReport:
    ok_rows = [r for r in rows if r.get("status") == STATUS_OK]
    errors = Counter(str(r.get("error")) for r in rows if r.get("status") != STATUS_OK)
    cols = _group_columns(names)
    varying = [c for c in cols if len({repr(r.get(c)) for r in rows}) > 1]
    buckets: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    for r in ok_rows:
        buckets.setdefault(tuple(repr(r.get(c)) for c in cols), []).append(r)
    groups = []
    for members in buckets.values():
        keys = {c: members[0].get(c) for c in cols}
        mean: dict[str, float] = {}
        std: dict[str, float] = {}
        for m in metrics:
            vals = [float(r[m]) for r in members if isinstance(r.get(m), int | float)]
            mean[m] = sum(vals) / len(vals) if vals else math.nan
            std[m] = _std(vals)
        groups.append(Group(keys, len(members), mean, std))
    groups.sort(key=lambda g: _sort_key({c: g.keys[c] for c in varying}))
    return JobReport(
        job,
        _job_kind(rows),
        len(rows),
        len(ok_rows),
        len(rows) - len(ok_rows),
        varying,
        groups,
        dict(errors.most_common()),
    )


def _front_analysis(jr: JobReport, rows: list[dict[str, Any]], plot_dir: Path | None) -> None:
    from semiactive.hil_sim import front

    ok = [r for r in rows if r.get("status") == STATUS_OK]
    jr.front = front.analyse(ok)
    jr.front_text = front.format_front(jr.front)
    if plot_dir is not None:
        for fr in jr.front:
            path = plot_dir / f"{_slug(jr.job)}-{front.plot_name(fr)}"
            try:
                jr.plots.append(front.plot_front(fr, path))
            except OSError as exc:
                raise UserError(f"{path}: cannot write plot: {exc}") from None


def _fmt(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.4g}"


def _cell(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def format_report(rep: Report) -> str:
    lines = [f"{rep.root}: {sum(j.runs for j in rep.jobs)} runs in {len(rep.jobs)} jobs"]
    for jr in rep.jobs:
        lines.append("")
        lines.append(
            f"job {jr.job or '(none)'} ({jr.kind}): {jr.runs} runs, {jr.ok} ok, {jr.failed} failed"
        )
        constant = {
            c: v for c, v in (jr.groups[0].keys.items() if jr.groups else []) if c not in jr.varying
        }
        if constant:
            lines.append("  " + ", ".join(f"{c} {_cell(v)}" for c, v in constant.items()))
        head = (
            [c.removeprefix("perturbation_") for c in jr.varying]
            + ["n"]
            + [f"{m} mean ± sd" for m in rep.metrics]
        )
        body = [
            [_cell(g.keys[c]) for c in jr.varying]
            + [str(g.n)]
            + [f"{_fmt(g.mean[m])} ± {_fmt(g.std[m])}" for m in rep.metrics]
            for g in jr.groups
        ]
        widths = [
            max(len(h), *(len(r[i]) for r in body)) if body else len(h) for i, h in enumerate(head)
        ]
        lines.append("  " + "  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
        for r in body:
            lines.append("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
        for err, n in list(jr.errors.items())[:5]:
            lines.append(f"  failed x{n}: {err}")
        if jr.front_text:
            lines.append(jr.front_text)
        for p in jr.plots:
            lines.append(f"  wrote {p}")
    return "\n".join(lines)


def _json_value(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _front_json(reports: list[Any]) -> Any:
    from semiactive.hil_sim import front

    return front.front_json(reports)


def report_json(rep: Report) -> dict[str, Any]:
    out: dict[str, Any] = {"dir": str(rep.root), "metrics": rep.metrics, "jobs": []}
    for jr in rep.jobs:
        out["jobs"].append(
            {
                "job": jr.job,
                "kind": jr.kind,
                "runs": jr.runs,
                "ok": jr.ok,
                "failed": jr.failed,
                "errors": jr.errors,
                "varying": jr.varying,
                "groups": [
                    {
                        **{k: _json_value(v) for k, v in g.keys.items()},
                        "n": g.n,
                        "mean": {k: _json_value(v) for k, v in g.mean.items()},
                        "std": {k: _json_value(v) for k, v in g.std.items()},
                    }
                    for g in jr.groups
                ],
                "front": _front_json(jr.front) if jr.front is not None else None,
                "plots": [str(p) for p in jr.plots],
            }
        )
    return out


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in text) or "job"


def write_plots(rep: Report, plot_dir: Path) -> list[Path]:
    """One comfort/road-holding plot per job and (scenario, vehicle, damper)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        plot_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{plot_dir}: cannot create the plot directory: {exc}") from None
    written: list[Path] = []
    for jr in rep.jobs:
        panels: dict[tuple[Any, ...], list[Group]] = {}
        for g in jr.groups:
            if all(math.isfinite(g.mean.get(m, math.nan)) for m in (X_METRIC, Y_METRIC)):
                key = (g.keys.get("scenario"), g.keys.get("vehicle"), g.keys.get("damper"))
                panels.setdefault(key, []).append(g)
        for (scenario, vehicle, damper), groups in panels.items():
            fig, ax = plt.subplots(figsize=(7, 5))
            lines: dict[str, list[Group]] = {}
            for g in groups:
                label = str(g.keys.get("controller"))
                pert = [
                    f"{c.removeprefix('perturbation_')}={_cell(g.keys[c])}"
                    for c in jr.varying
                    if c.startswith("perturbation_")
                ]
                if pert:
                    label += " (" + ", ".join(pert) + ")"
                lines.setdefault(label, []).append(g)
            for label, members in lines.items():
                members.sort(key=lambda g: _sort_key({"s": g.keys.get("setting")}))
                xs = [g.mean[X_METRIC] for g in members]
                ys = [g.mean[Y_METRIC] for g in members]
                xe = [0.0 if math.isnan(g.std[X_METRIC]) else g.std[X_METRIC] for g in members]
                ye = [0.0 if math.isnan(g.std[Y_METRIC]) else g.std[Y_METRIC] for g in members]
                ax.errorbar(
                    xs,
                    ys,
                    xerr=xe,
                    yerr=ye,
                    marker="o",
                    ms=4,
                    capsize=2,
                    linestyle="-" if len(members) > 1 else "none",
                    label=label,
                )
            ax.set_xlabel("RMS dynamic tire force [N]")
            ax.set_ylabel("Wk-weighted RMS sprung acceleration [m/s²]")
            ax.set_title(f"{jr.job}: {scenario}, {vehicle} car, damper {damper}")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
            stem = f"{_slug(jr.job)}-{_slug(Path(str(scenario)).stem)}-{vehicle}"
            path = plot_dir / f"{stem}-{_slug(str(damper))}.png"
            fig.tight_layout()
            try:
                save_figure(fig, path, dpi=110)
            except OSError as exc:
                raise UserError(f"{path}: cannot write plot: {exc}") from None
            finally:
                plt.close(fig)
            jr.plots.append(path)
            written.append(path)
    return written
