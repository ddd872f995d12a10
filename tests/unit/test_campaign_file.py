"""Campaign files: axes, ranges, expansion, clean errors (exit 2, nothing written), plan."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from semiactive.campaign.spec_file import FloatRange, load_campaign, parse_campaign
from semiactive.cli import main
from semiactive.config import ConfigError

GOOD = """
name: robustness
jobs:
  - name: grid
    kind: simulate
    scenario: [bump, rough]
    damper: [default, thesis]
    controller:
      - adaptive
      - {preset: constant_current, setting: {start: 0.5, stop: 2.0, step: 0.5}}
    seed: {start: 1, stop: 3}
    perturbation:
      latency: [0.0, 0.005]
      sensor_rate_hz: [null, 200]
"""


def _write(tmp_path: Path, text: str, name: str = "c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_the_cartesian_product(tmp_path: Path) -> None:
    c = load_campaign(_write(tmp_path, GOOD))
    # 2 scenarios x 2 dampers x (1 + 4 controller settings) x 3 seeds x 2 latencies x 2 rates
    assert c.count() == 2 * 2 * 5 * 3 * 2 * 2 == 240
    runs = list(c.runs())
    assert len(runs) == 240 and len({s.key() for _, _, s in runs}) == 240
    assert {s.damper for _, _, s in runs} == {"default", "thesis"}
    job, kind, first = runs[0]
    assert (job, kind) == ("grid", "simulate")
    assert (first.scenario, first.controller, first.setting, first.seed) == (
        "bump",
        "adaptive",
        None,
        1,
    )
    settings = sorted({s.setting for _, _, s in runs if s.controller == "constant_current"})
    assert settings == [0.5, 1.0, 1.5, 2.0]
    assert {s.perturbation.sensor_rate_hz for _, _, s in runs} == {None, 200.0}


def test_ranges_include_stop_on_the_grid_without_float_noise() -> None:
    values = FloatRange(start=0.0, stop=4.2, step=0.1).values()
    assert len(values) == 43 and values[3] == 0.3 and values[-1] == 4.2
    assert FloatRange(start=500, stop=8000, step=1000).values()[-1] == 7500


def test_relative_scenario_paths_resolve_against_the_campaign_file(tmp_path: Path) -> None:
    sub = tmp_path / "camp"
    sub.mkdir()
    (sub / "short.yaml").write_text(
        "speed: 10.0\nduration: 0.5\nroad: {segments: [{kind: flat, length: 10}]}\n"
    )
    text = "jobs:\n  - {name: a, kind: simulate, scenario: short.yaml, controller: adaptive}\n"
    c = load_campaign(_write(sub, text))
    ((_, _, spec),) = list(c.runs())
    assert spec.scenario == str((sub / "short.yaml").resolve())


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("jobs: []", "c.yaml: jobs: List should have at least 1 item"),
        (
            "jobs:\n  - {name: a, kind: simulate, scenario: bump, controller: adaptive, "
            "seed: {start: 3, stop: 1}}",
            "c.yaml: jobs.0.seed: stop (1) is below start (3)",
        ),
        (
            "jobs:\n  - {name: a, kind: simulate, scenario: bump, controller: adaptive, "
            "perturbation: {latency: [0, -0.1]}}",
            "c.yaml: jobs.0.perturbation.latency: must be >= 0 (got -0.1)",
        ),
        (
            "jobs:\n  - {name: a, kind: simulate, scenario: bump, controller: adaptive, "
            "perturbation: {lag: 1}}",
            "c.yaml: jobs.0.perturbation.lag: unknown key",
        ),
        (
            "jobs:\n  - {name: a, kind: simulate, scenario: [bump, nowhere], controller: adaptive}",
            "c.yaml: jobs.0.scenario.1: unknown scenario 'nowhere'",
        ),
        (
            "jobs:\n  - {name: a, kind: simulate, scenario: bump, controller: [adaptive, "
            "{preset: warp_drive}]}",
            "c.yaml: jobs.0.controller.1: unknown controller preset 'warp_drive'",
        ),
        (
            "jobs:\n  - {name: a, kind: simulate, scenario: bump, damper: balsa, "
            "controller: adaptive}",
            "c.yaml: jobs.0.damper: unknown damper variant 'balsa'",
        ),
        ("jobs:\n  - {name: a, kind: sweep}", "c.yaml: jobs.0.kind: job kind must be"),
        (
            "jobs:\n  - {name: a, kind: simulate, scenario: bump, controller: adaptive}\n"
            "  - {name: a, kind: simulate, scenario: rough, controller: adaptive}",
            "'a' is used by an earlier job",
        ),
        ("jobs: [\n", "c.yaml: invalid YAML"),
    ],
)
def test_errors_name_the_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        load_campaign(_write(tmp_path, text))
    assert message in str(exc.value)


def test_malformed_campaign_exits_2_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = _write(tmp_path, "jobs:\n  - {name: a, kind: simulate, scenario: bump}\n")
    out = tmp_path / "results"
    assert main(["sim", "campaign", "run", str(bad), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "c.yaml: jobs.0.controller: required key missing" in err
    assert not out.exists()
    assert main(["sim", "campaign", "plan", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml: file not found" in capsys.readouterr().err


def test_parse_rejects_a_non_mapping() -> None:
    with pytest.raises(ConfigError, match=r"x.yaml: \(top level\): expected a mapping"):
        parse_campaign(["jobs"], "x.yaml")


def test_plan_counts_runs_and_estimates_cpu_from_measured_speed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    camp = _write(
        tmp_path,
        "name: p\njobs:\n  - {name: a, kind: simulate, scenario: bump, "
        "controller: adaptive, seed: {start: 1, stop: 10}}\n",
    )
    assert main(["sim", "campaign", "plan", str(camp), "--json", "--workers", "2"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["runs"] == 10
    speed = data["speeds"]["quarter"]
    assert speed > 1.0  # measured, simulated s per CPU s
    # 10 runs of the 3 s bump at the measured speed
    assert data["cpu_s"] == pytest.approx(10 * 3.0 / speed)
    assert data["wall_s"] == pytest.approx(data["cpu_s"] / 2)
    assert main(["sim", "campaign", "plan", str(camp)]) == 0
    text = capsys.readouterr().out
    assert "campaign p: 10 runs" in text and "measured now" in text


def test_the_daemon_import_path_does_not_import_dask_or_pyarrow() -> None:
    # what `semiactive run` imports: the full parser (every command module), then the daemon;
    # nor the batched simulator and numba (the `sim` extra, issue 21)
    code = (
        "import sys, semiactive.cli as c; c.build_parser(); import semiactive.daemon.cli;"
        "import semiactive.campaign, semiactive.campaign.cli;"
        "print([m for m in ('dask', 'distributed', 'pyarrow', 'matplotlib', 'foxglove',"
        " 'semiactive.daemon.live', 'semiactive.logtools.replay', 'numba', 'llvmlite',"
        " 'semiactive.hil_sim.batch', 'semiactive.hil_sim.batch_kernel',"
        " 'semiactive.hil_sim.batch_layout') if m in sys.modules])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout
    assert out.strip() == "[]"


def test_the_campaign_command_is_under_sim(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["sim", "campaign", "--help"])
    assert "plan" in capsys.readouterr().out


def test_the_shipped_example_campaign_is_valid(repo_root: Path) -> None:
    c = load_campaign(repo_root / "campaigns" / "robustness.yaml")
    counts = c.job_counts()
    # perturbed: 4 controllers x 6 seeds x 2 x 2 x 2; mass-and-map: 6 settings x 6 seeds x 3 x 3
    assert counts["perturbed"] == 4 * 6 * 8
    assert counts["mass-and-map"] == 6 * 6 * 9
    assert counts["front-rough"] > 6 * 43  # every current and damping on each seed
