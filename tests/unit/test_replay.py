"""``semiactive replay``: the daemon's cycle code on recorded frames gives the recorded commands.

tests/data/replay_lockstep.mcap is a lockstep HIL recording (tests/data/make_replay_log.py).
It is the regression test of every controller change: a change that alters a command makes
``test_the_recorded_log_replays_bit_identically`` fail; if the change is meant, regenerate the
log with the script (and say so in the commit).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from semiactive.cli import main
from semiactive.config import builtin_config_path, load_config
from semiactive.hil.inprocess import run_virtual
from semiactive.hil_sim.node_cli import shortened
from semiactive.hil_sim.scenario import load_scenario
from semiactive.logtools.replay import (
    ReplayError,
    _interleave,
    format_table,
    report,
    run_replay,
)
from semiactive.recording import McapRecorder, iter_mcap_json, read_cycles, read_metadata

ROOT = Path(__file__).resolve().parents[2]
LOG = ROOT / "tests" / "data" / "replay_lockstep.mcap"
CONFIG = ROOT / "config" / "sts.yaml"


def _config_with(tmp_path: Path, old: str, new: str, name: str = "changed.yaml") -> Path:
    text = CONFIG.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


def test_the_recording_keeps_what_a_replay_needs() -> None:
    meta = read_metadata(LOG)
    cfg = json.loads(meta["config_json"])
    assert cfg["controller"]["trigger"] == "sync" and cfg["controller"]["kind"] == "adaptive"
    assert "format: semiactive-damper-map" in meta["damper_map_text"]
    assert "BO_ " in meta["dbc_text"]


def test_the_recorded_log_replays_bit_identically() -> None:
    result = run_replay(LOG)
    rep = report(result)
    assert rep["identical"], (
        format_table(rep) + "\n\nthe commands of the recorded drive changed; if that is meant, "
        "regenerate the log: .venv/bin/python tests/data/make_replay_log.py"
    )
    assert rep["cycles"] == {"recorded": 800, "replayed": 800, "compared": 800}
    assert rep["differences"] == {
        "duty": 0,
        "current": 0,
        "mode": 0,
        "failsafe": 0,
        "estimator_outputs": 0,
    }
    # every frame the daemon sent (commands with counters and CRCs, status frames) byte for byte
    tx = rep["tx_frames"]
    assert tx["compared"] == tx["replayed"] > 800 and tx["differing"] == 0
    assert tx["recorded"] == tx["replayed"] + 1  # the failsafe command at stop
    # the recording went through FAILSAFE (the IMU dropout) and back: more than one mode
    assert {"ACTIVE", "FAILSAFE"} <= {c["mode"] for c in read_cycles(LOG)}


def test_a_fresh_hil_recording_replays_bit_identically(tmp_path: Path) -> None:
    # the recording path of today's daemon (not only the stored log): HIL lockstep, full car
    cfg = load_config(builtin_config_path())
    scenario = shortened(load_scenario(ROOT / "scenarios" / "faults" / "dropout.yaml"), 0.3)
    run = run_virtual(cfg, scenario, "skyhook", tmp_path / "hil", lockstep=True)
    (log,) = run.log_files
    rep = report(run_replay(log))
    assert rep["identical"], format_table(rep)
    assert rep["cycles"]["compared"] == run.daemon["cycles"] == 300


def test_a_changed_config_is_reported_different(tmp_path: Path) -> None:
    changed = _config_with(tmp_path, "  kind: clipped_optimal", "  kind: skyhook")
    rep = report(run_replay(LOG, str(changed)))
    assert not rep["identical"]
    assert rep["controller"] == "skyhook"
    assert rep["differences"]["duty"] > 0 and rep["tx_frames"]["differing"] > 0
    # (alphas differ first: the estimator's warm-up cycles do not drive the currents)
    assert set(rep["first_difference"]["fields"]) & {"duty", "outputs"}
    assert rep["where"], "the differing stretches are listed"
    changed_corners = [c for c in rep["corners"].values() if c["cycles_differing"]]
    assert changed_corners
    for c in changed_corners:
        assert c["max_abs_current_change_a"] > 0.0
        assert c["damper_force_change_rms_n"] > 0.0
    total = sum(c["cycles_differing"] for c in rep["corners"].values())
    assert total >= rep["differences"]["duty"]


def test_cli_exit_codes_json_and_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(LOG)]) == 0
    assert "IDENTICAL" in capsys.readouterr().out
    changed = _config_with(tmp_path, "  kind: clipped_optimal", "  kind: groundhook")
    out = tmp_path / "out"
    code = main(["replay", str(LOG), "--config", str(changed), "--json", "--out", str(out)])
    assert code == 1
    rep = json.loads(capsys.readouterr().out)
    assert rep["identical"] is False and rep["controller"] == "groundhook"
    assert json.loads((out / "replay.json").read_text()) == rep
    assert "DIFFERENT" in (out / "replay.txt").read_text()
    assert (out / "replay.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_inputs_are_one_line_errors_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    # a recording without the replay metadata (a daemon before replay existed)
    old = tmp_path / "old.mcap"
    rec = McapRecorder(old, {"vehicle": "x", "trigger": "sync", "rate_hz": "1000"})
    rec.close()
    # a truncated recording
    cut = tmp_path / "cut.mcap"
    data = LOG.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    rate = _config_with(tmp_path, "rate_hz: 1000", "rate_hz: 500")
    secoc = _config_with(tmp_path, "authenticate: []", "authenticate: [IMU]", "secoc.yaml")
    secoc.write_text(secoc.read_text().replace("fd: false", "fd: true", 1))
    a_file = tmp_path / "a-file"
    a_file.write_text("keep")
    cases = [
        (["replay", str(old), "--out", str(out)], "holds no config"),
        (["replay", str(tmp_path / "none.mcap"), "--out", str(out)], "file not found"),
        (["replay", str(cut), "--out", str(out)], "cut.mcap"),
        (["replay", str(LOG), "--config", str(rate), "--out", str(out)], "rate_hz 500"),
        (["replay", str(LOG), "--out", str(a_file)], "not a directory"),
        (["replay", str(LOG), "--config", str(secoc), "--out", str(out)], "SecOC"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()
    assert a_file.read_text() == "keep"
    with pytest.raises(ReplayError):
        run_replay(old)


def test_timer_frames_keep_the_log_order_and_get_their_receive_time() -> None:
    # cycles start at wall 100.000 s (t=0.0) and 100.001 s (t=0.001); 100 us each
    def cycle(t: float, end_ns: int) -> tuple[str, int, dict[str, object]]:
        return ("/control/cycle", end_ns, {"t": t, "exec_us": 100.0})

    def frame(ns: int) -> tuple[str, int, dict[str, object]]:
        return ("/can/rx", ns, {"timestamp": ns * 1e-9, "id": 0x30, "data": "00"})

    records = [
        frame(99_999_500_000),
        cycle(0.0, 100_000_100_000),
        frame(100_000_400_000),
        cycle(0.001, 100_001_100_000),
        frame(100_001_200_000),
    ]
    order = list(_interleave(iter(records)))
    assert [k for k, _ in order] == ["frame", "cycle", "frame", "cycle", "frame"]
    times = [item[1] for kind, item in order if kind == "frame"]  # type: ignore[index]
    assert times[0] == pytest.approx(0.0)  # before the first cycle: clamped at the start
    assert times[1] == pytest.approx(0.0004)
    assert times[2] == pytest.approx(0.0012)
    # with the daemon clock's origin on the wall clock (the tick event): the log time less it,
    # held between the cycles the frame came between
    order = list(_interleave(iter(records), origin_wall_ns=99_999_990_000))
    times = [item[1] for kind, item in order if kind == "frame"]  # type: ignore[index]
    assert times == pytest.approx([0.0, 0.00041, 0.00121])
    late = [cycle(0.0, 100_000_100_000), frame(100_005_000_000), cycle(0.001, 100_001_100_000)]
    kinds_items = list(_interleave(iter(late), origin_wall_ns=99_999_990_000))
    assert [k for k, _ in kinds_items] == ["cycle", "frame", "cycle"]
    assert kinds_items[1][1][1] == pytest.approx(0.001)  # type: ignore[index]  # held before


def test_a_real_time_hil_recording_replays(tmp_path: Path) -> None:
    # trigger: timer, both sides on their own clocks: the frames' receive times are estimated
    # (not recorded), so a frame landing within the estimate's error (tens of us) of a stale
    # limit could be judged differently; measured 0 differences, allowed at most 2 cycles
    cfg = load_config(builtin_config_path())
    scenario = shortened(load_scenario(ROOT / "scenarios" / "faults" / "dropout.yaml"), 0.6)
    run = run_virtual(cfg, scenario, "adaptive", tmp_path / "hil", lockstep=False)
    (log,) = run.log_files
    rep = report(run_replay(log))
    assert rep["trigger"] == "timer"
    # (a loaded machine misses deadlines: the count of cycles run varies, 160..760 seen)
    assert rep["cycles"]["recorded"] == rep["cycles"]["replayed"] == run.daemon["cycles"] > 10
    assert rep["differences"]["duty"] <= 2, format_table(rep)


def test_a_cycle_record_the_log_dropped_does_not_shift_the_comparison(tmp_path: Path) -> None:
    # the log's queue may drop records (counted by the daemon): rewrite the log without the
    # record of cycle 400; the other 799 still compare equal, the gap is reported
    meta = {k: v for k, v in read_metadata(LOG).items() if k != "format_version"}
    out = tmp_path / "gap.mcap"
    rec = McapRecorder(out, meta)
    for topic, t_ns, payload in iter_mcap_json(
        LOG, ["/can/rx", "/can/tx", "/control/cycle", "/events"]
    ):
        if topic == "/control/cycle":
            if payload["cycle"] != 400:
                rec.cycle(payload, t_ns)
        elif topic == "/events":
            fields = {k: v for k, v in payload.items() if k not in ("kind", "message")}
            rec.event(payload["kind"], payload["message"], t_ns, **fields)
        else:
            rec.frame(
                "rx" if topic == "/can/rx" else "tx",
                payload["timestamp"],
                payload["id"],
                bytes.fromhex(payload["data"]),
                is_extended=payload.get("extended", False),
                log_time_ns=t_ns,
            )
    rec.close()
    rep = report(run_replay(out))
    assert rep["cycles"] == {"recorded": 799, "replayed": 800, "compared": 799}
    assert rep["differences"]["duty"] == 0 and rep["tx_frames"]["differing"] == 0
    assert not rep["identical"]
    assert any("1 replayed cycle(s) have no record" in n for n in rep["notes"])
