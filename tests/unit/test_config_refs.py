"""File references of a config (``dbc:``, ``damper_map:``) resolved once, by Config.resolve_ref.

The bug of issue 13: ``semiactive run --check --config cfgdir/v.yaml`` with
``dbc: ../dbc/semiactive.dbc`` looked for ``cfgdir/cfgdir/../dbc/semiactive.dbc`` (resolved
twice). Every command that loads a config's DBC or damper map is run here with a relative
``--config`` whose references are relative too, from the directory above it.
"""

from __future__ import annotations

import json
from pathlib import Path

import can
import pytest
from test_calibration_simlog import SMALL_PLAN, run_cli, write_sim_log

from semiactive.config import BUILTIN_PREFIX, builtin_config_path, builtin_name, load_config
from semiactive.damper_file import BUILTIN_DEFAULT_PATH, damper_map_for
from semiactive.firmware_interface.codec import builtin_dbc_path, database_for

CFG = "cfgdir/v.yaml"


@pytest.fixture
def rel_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """``cfgdir/v.yaml`` naming ``../dbc/semiactive.dbc`` and ``../maps/d.yaml``; cwd is its
    parent, so ``--config cfgdir/v.yaml`` is relative and so are both references in it."""
    for sub in ("cfgdir", "dbc", "maps"):
        (tmp_path / sub).mkdir()
    (tmp_path / "dbc" / "semiactive.dbc").write_bytes(builtin_dbc_path().read_bytes())
    (tmp_path / "maps" / "d.yaml").write_bytes(BUILTIN_DEFAULT_PATH.read_bytes())
    text = (
        builtin_config_path()
        .read_text(encoding="utf-8")
        .replace("damper_map: builtin:default", "damper_map: ../maps/d.yaml")
        .replace("dbc: builtin:semiactive", "dbc: ../dbc/semiactive.dbc")
    )
    assert "../maps/d.yaml" in text and "../dbc/semiactive.dbc" in text
    (tmp_path / CFG).write_text(text, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_resolve_ref_joins_a_relative_reference_once(rel_config: Path) -> None:
    cfg = load_config(CFG)
    assert cfg.resolve_ref(cfg.dbc) == str(Path("cfgdir/../dbc/semiactive.dbc"))
    assert cfg.resolve_ref(cfg.dbc, absolute=True) == str(rel_config / "dbc" / "semiactive.dbc")
    assert cfg.resolve_ref("builtin:semiactive", absolute=True) == "builtin:semiactive"
    assert cfg.resolve_ref("/abs/d.yaml") == "/abs/d.yaml"
    assert builtin_name(BUILTIN_PREFIX + "default") == "default"
    assert builtin_name("maps/builtin:x.yaml") is None


def test_the_loaders_read_the_files_named_by_the_config(rel_config: Path) -> None:
    cfg = load_config(CFG)
    assert database_for(cfg).path.resolve() == rel_config / "dbc" / "semiactive.dbc"
    assert Path(damper_map_for(cfg).source).resolve() == rel_config / "maps" / "d.yaml"


def test_run_check(rel_config: Path) -> None:
    rc, out, err = run_cli(["run", "--check", "--config", CFG])
    assert rc == 0, err
    assert "OK" in out and "d.yaml" in out and "semiactive.dbc" in out


def test_run_check_names_the_missing_dbc_once_resolved(rel_config: Path) -> None:
    (rel_config / "dbc" / "semiactive.dbc").unlink()
    rc, _, err = run_cli(["run", "--check", "--config", CFG])
    assert rc == 2
    assert f"{Path('cfgdir/../dbc/semiactive.dbc')}: DBC file not found" in err


def test_sim_node(rel_config: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import semiactive.hil_sim.node_cli as node_cli

    # the node in real time for 50 ms on a virtual bus nobody else is on (the CLI refuses
    # virtual buses because a second process could not share them)
    monkeypatch.setattr(
        node_cli, "_open_bus", lambda text, cfg: can.Bus(channel="refs", interface="virtual")
    )
    rc, out, err = run_cli(
        ["sim", "node", "--scenario", "bump", "--config", CFG, "--duration", "0.05", "--json"]
    )
    assert rc == 0, err
    stats = json.loads(out.strip().splitlines()[-1])
    assert stats["scenario"] == "bump"


def test_calibrate_fit(rel_config: Path) -> None:
    log, _ = write_sim_log(rel_config / "run.mcap", SMALL_PLAN)
    out = rel_config / "fitted.yaml"
    rc, stdout, err = run_cli(
        ["calibrate", "fit", str(log), "--config", CFG, "-o", str(out), "--force", "--json"]
    )
    assert rc == 0, err
    (entry,) = json.loads(stdout)["inputs"]
    assert entry["frames"]["frames"] > 0 and out.exists()


def test_analyze_fallback(rel_config: Path) -> None:
    rc, out, err = run_cli(["analyze", "fallback", "--config", CFG, "--json"])
    assert rc == 0, err
    assert json.loads(out)["suggested_failsafe_current_A"] > 0


def test_hil_run(rel_config: Path) -> None:
    rc, out, err = run_cli(
        [
            "hil",
            "run",
            "--scenario",
            "bump",
            "--config",
            CFG,
            "--controllers",
            "passive",
            "--lockstep",
            "--duration",
            "0.3",
            "--no-plots",
            "--json",
            "--out",
            "hil-out",
        ]
    )
    assert rc == 0, err
    assert json.loads(out)
    assert list((rel_config / "hil-out").rglob("*.mcap"))
