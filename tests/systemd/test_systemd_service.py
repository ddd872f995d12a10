"""The systemd tier: ``semiactive.service`` installed as the README's vehicle install says and run
by systemd as PID 1 on a vcan ``can0``, checked with systemctl, journalctl and can-utils
(issue 16). ``make test-systemd`` runs it in the vcan-vm guest booted with systemd as init
(``VCAN_VM_INIT=systemd``) where the host has no SocketCAN, natively where it has systemd and
vcan.

One installation, phases in order (each builds on the state the previous one left):

1. start: READY within TimeoutStartSec, state, dynamic user, SCHED_FIFO 40, memory locked,
   the watchdog fed; the vehicle node (``semiactive sim node --lockstep`` on can0, the config's
   trigger is ``sync``) brings the mode to ACTIVE; systemd-networkd configured can0 with
   80-can0.network;
2. watchdog: ``kill -STOP`` -> killed by the watchdog, restarted (NRestarts 1); the node's
   amplifier reports COMMAND_TIMEOUT and drives the fallback current (candump), and recovers on
   the new daemon's commands;
3. reload: a calibration fitted by ``semiactive calibrate fit`` as root (before the start, while
   the guest's CPU is free: _fit_calibration) is picked up by the DynamicUser service; a broken
   file is refused and the old map kept;
4. crash: from here the config has the shipped trigger (``timer`` at 1 kHz, which the guest
   cannot sustain: the issue's load case). SIGKILL -> restarted by Restart=on-failure, a new
   log file, the old one readable up to its last chunk;
5. reload under that load (the issue's "10 s");
6. can0 deleted -> the unit stops (BindsTo), exit 0 with a bounded log close; can0 created
   again -> systemd-networkd brings it up and the unit starts by itself;
7. stop with a log backlog: failsafe command on the bus (candump) before the exit, exit 0, the
   log closed with its summary and a counted loss, well within TimeoutStopSec.

The figures (start, reload and stop times, dropped records) are printed as a table at the end
and written to systemd-out/figures.json. Python is ~12x slower in the guest: the phases are short
and the assertions are on behaviour; the times are those of the guest.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import stat
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from sdkit import (
    BIN,
    CALIBRATION,
    CAN,
    CONFIG,
    FIGURES,
    IN_VCAN_VM,
    LOG_DIR,
    NETWORK_FILE,
    ROOT,
    SYSTEM_PYTHON,
    UNIT,
    UNIT_FILE,
    VENV,
    Candump,
    Frame,
    Journal,
    mono_us,
    parse_usec,
    run,
    show,
    show_int,
    t_us,
    wait_for,
)

from semiactive.config import Config, load_config
from semiactive.firmware_interface.codec import Database, load_database
from semiactive.firmware_interface.frames import ControllerMode
from semiactive.recording import RecordingError, read_events, read_frames

pytestmark = [pytest.mark.systemd, pytest.mark.timeout(1200)]

SYNC_ID, CMD_ID, AMP_ID, STATUS_ID = 0x010, 0x020, 0x040, 0x200
START_WAIT_S = 240.0  # generous: the guest under a loaded host; TimeoutStartSec is asserted
ACTIVE_WAIT_S = 240.0
FLOOD_ID = "7E0"


@dataclass
class Tier:
    out: Path
    cfg: Config
    db: Database
    journal: Journal
    candump: Candump | None
    node: subprocess.Popen[str] | None = None
    node_stats: dict[str, Any] = field(default_factory=dict)
    restarts: int = 0
    fitted_text: str = ""
    marks: dict[str, Any] = field(default_factory=dict)

    def new_candump(self, name: str) -> None:
        if self.candump is not None:
            self.candump.stop()
        self.candump = _candump(self.out / name)

    def node_exited(self) -> bool:
        return self.node is not None and self.node.poll() is not None

    def frames(self) -> list[Frame]:
        assert self.candump is not None
        return self.candump.frames()


def _candump(path: Path) -> Candump:
    return Candump(path, (SYNC_ID, CMD_ID, AMP_ID, STATUS_ID))


def _tier_config_text() -> str:
    """config/sts.yaml as installed on the vehicle, with the two edits the tier needs."""
    text = (ROOT / "config" / "sts.yaml").read_text()
    # lockstep with the vehicle node: the guest cannot run the 1 kHz loop in real time
    text, n1 = re.subn(r"(?m)^(\s*trigger:\s*)timer\b", r"\1sync", text)
    # a calibration file of its own, next to the config, for the reload phase
    text, n2 = re.subn(r"(?m)^(\s*damper_map:\s*)builtin:default\b", r"\1damper.yaml", text)
    assert n1 == n2 == 1, "config/sts.yaml changed shape: update the tier's edits"
    return text


def _prebuilt_venv() -> Path | None:
    """``$SEMIACTIVE_SYSTEMD_VENV``: the service's venv, made beforehand by the README's commands
    (``/usr/bin/python3 -m venv``, ``pip install`` of this checkout's wheel) on the host of the
    guest, where pip's byte-compiling does not take minutes. Not usable below /home, /root or
    /run/user: the unit's ProtectHome=yes hides those (then the venv is made here, at /opt).
    Below /tmp or /var/tmp (a clone there) the unit's PrivateTmp=yes hides it too: in the guest
    :func:`_expose_venv` mounts it at /opt; elsewhere the venv is made at /opt."""
    text = os.environ.get("SEMIACTIVE_SYSTEMD_VENV")
    if not text:
        return None
    venv = Path(text).resolve()
    if any(venv.is_relative_to(p) for p in ("/home", "/root", "/run/user")):
        return None
    if _under_private_tmp(venv) and not IN_VCAN_VM:
        return None
    return venv if (venv / "bin" / "semiactive").exists() else None


def _under_private_tmp(path: Path) -> bool:
    return any(path.is_relative_to(p) for p in ("/tmp", "/var/tmp"))


def _expose_venv(venv: Path) -> Path:
    """The prebuilt venv where the service can see it: below /tmp or /var/tmp (PrivateTmp=yes
    gives the service its own, empty ones) it is bind-mounted at /opt/semiactive (guest only: its
    root is a throw-away overlay) and its ``semiactive`` script's ``#!`` line pointed there
    (pip wrote the build path). Copying it instead would be ~700 MB over 9p."""
    if not _under_private_tmp(venv):
        return venv
    run(["mkdir", "-p", str(VENV)])
    run(["mount", "--bind", str(venv), str(VENV)])
    script = VENV / "bin" / "semiactive"
    first, rest = script.read_text().split("\n", 1)
    assert first.startswith("#!") and first.endswith("/bin/python3"), first
    script.write_text(f"#!{VENV}/bin/python3\n{rest}")
    return VENV


def _install(out: Path) -> dict[str, float]:
    """README "Installing the service on a vehicle", step by step; returns step times [s]."""
    times: dict[str, float] = {}
    prebuilt = _prebuilt_venv()
    t = time.monotonic()
    if prebuilt is not None:  # made by `make test-systemd` on the host, the same commands
        venv = _expose_venv(prebuilt)
    else:
        wheelhouse = os.environ.get("SEMIACTIVE_WHEELHOUSE")
        venv = VENV
        run([str(SYSTEM_PYTHON), "-m", "venv", str(venv)])
        times["venv"] = time.monotonic() - t
        t = time.monotonic()
        pip = [str(venv / "bin" / "pip"), "install", "-q"]
        if wheelhouse:  # built from this checkout by `make test-systemd` (the guest is offline)
            pip += ["--no-index", "--find-links", wheelhouse, "semiactive"]
        else:
            pip += [str(ROOT)]
        run(pip)
        times["pip install"] = time.monotonic() - t
    # the venv is the system Python's, so the DynamicUser service can execute it
    cfg_text = (venv / "pyvenv.cfg").read_text()
    assert re.search(r"(?m)^home = /usr/bin$", cfg_text), cfg_text
    run(["ln", "-sf", str(venv / "bin" / "semiactive"), str(BIN)])
    staged = out / "vehicle.yaml"
    staged.write_text(_tier_config_text())
    run(["install", "-d", str(CONFIG.parent)])
    run(["install", "-m", "0644", str(staged), str(CONFIG)])
    run(
        [
            "install",
            "-m",
            "0644",
            str(ROOT / "semiactive/data/default_damper.yaml"),
            str(CALIBRATION),
        ]
    )
    t = time.monotonic()
    check = run([str(BIN), "run", "--check", "--config", str(CONFIG)])
    times["run --check"] = time.monotonic() - t
    assert ": OK:" in check.stdout and "trigger sync" in check.stdout, check.stdout
    run(
        [
            "install",
            "-m",
            "0644",
            str(ROOT / "systemd/80-can0.network"),
            str(NETWORK_FILE.parent) + "/",
        ]
    )
    run(
        [
            "install",
            "-m",
            "0644",
            str(ROOT / "systemd/semiactive.service"),
            str(UNIT_FILE.parent) + "/",
        ]
    )
    run(
        [
            "install",
            "-D",
            "-m",
            "0644",
            str(ROOT / "docs/daemon.md"),
            "/usr/local/share/doc/semiactive/daemon.md",
        ]
    )
    return times


def _start_node(tier: Tier) -> None:
    """The simulated vehicle, lockstep: SYNC each period, waits for the daemon's command."""
    args = [str(BIN), "sim", "node", "--scenario", str(ROOT / "scenarios" / "rough.yaml")]
    args += ["--config", str(CONFIG), "--bus", f"socketcan:{CAN}", "--lockstep", "--json"]
    # while the daemon is away the node goes on at one period per 10 ms, so its amplifier's
    # command timeout (20 periods) runs out and the coil current settles at the fallback
    # (tau 10 periods) in the few seconds before the restarted daemon (SCHED_FIFO while it
    # imports) takes the guest's CPU
    args += ["--reply-timeout", "0.3", "--lost-poll", "0.01", "--startup-timeout", "600"]
    args += ["--progress", "5"]
    tier.node = subprocess.Popen(
        args,
        stdout=(tier.out / "node.out").open("w"),
        stderr=(tier.out / "node.err").open("w"),
        text=True,
    )


def _node_err(tier: Tier) -> str:
    p = tier.out / "node.err"
    return p.read_text() if p.exists() else ""


def _can0_up() -> bool:
    r = run(["ip", "link", "show", CAN], check=False)
    return r.returncode == 0 and re.search(r"<[^>]*\bUP\b", r.stdout) is not None


def _stop_node(tier: Tier) -> None:
    node = tier.node
    if node is None:
        return
    tier.node = None
    if node.poll() is None:
        node.send_signal(signal.SIGINT)
        try:
            node.wait(120)
        except subprocess.TimeoutExpired:
            node.kill()
            node.wait()
    lines = (tier.out / "node.out").read_text().strip().splitlines()
    if lines:
        with contextlib.suppress(ValueError):
            tier.node_stats = json.loads(lines[-1])


def _wait_running(tier: Tier, after_us: int, what: str) -> dict[str, str]:
    """Wait until the unit is active with a main process started after ``after_us``."""

    def probe() -> dict[str, str] | None:
        p = show(
            "ActiveState",
            "SubState",
            "MainPID",
            "NRestarts",
            "ExecMainStartTimestampMonotonic",
            "ActiveEnterTimestampMonotonic",
            "StatusText",
        )
        started = int(p["ExecMainStartTimestampMonotonic"] or 0)
        if p["ActiveState"] == "active" and p["SubState"] == "running" and started > after_us:
            return p
        return None

    return wait_for(f"{UNIT} running ({what})", probe, START_WAIT_S)


def _record_start(label: str, p: dict[str, str], request_us: int) -> float:
    """READY (ActiveEnter) minus exec: what TimeoutStartSec bounds; asserts the bound."""
    timeout = parse_usec(show("TimeoutStartUSec")["TimeoutStartUSec"])
    exec_us = int(p["ExecMainStartTimestampMonotonic"])
    ready_us = int(p["ActiveEnterTimestampMonotonic"])
    ready_s = (ready_us - exec_us) / 1e6
    FIGURES.add(
        f"start: {label}",
        round(ready_s, 2),
        f"{ready_s:.1f} s",
        f"exec -> READY=1 (TimeoutStartSec {timeout:g} s); request -> READY "
        f"{(ready_us - request_us) / 1e6:.1f} s",
    )
    assert 0 < ready_s < timeout, f"{label}: READY after {ready_s:.1f} s"
    return ready_s


def _wait_mode(prefix: str, timeout: float = ACTIVE_WAIT_S) -> str:
    def probe() -> str | None:
        text = show("StatusText")["StatusText"]
        return text if text.startswith(prefix) else None

    return wait_for(f"StatusText {prefix}...", probe, timeout, interval=1.0)


def _decode(db: Database, f: Frame) -> dict[str, Any]:
    return dict(db.dbc.decode_message(f.can_id, f.data, decode_choices=False))


def _fallback_current(cfg: Config) -> float:
    return cfg.amplifier.fallback_duty * cfg.amplifier.max_current


def _realtime_of(mono: int) -> float:
    """CLOCK_MONOTONIC [us] -> CLOCK_REALTIME [s] (candump's clock), now's offset."""
    return time.time() - (time.monotonic() - mono / 1e6)


def _log_files() -> list[Path]:
    return sorted(LOG_DIR.glob("semiactive-*.mcap"))


def _readable_frames(path: Path) -> list[Any]:
    try:
        return list(read_frames(path, allow_truncated=True))
    except RecordingError:
        return []


def _flood(n: int) -> None:
    """Frames of an unknown id (rejected, but logged): fills the log quickly."""
    run(["cangen", CAN, "-I", FLOOD_ID, "-L", "8", "-D", "i", "-g", "0", "-n", str(n), "-i"])


@pytest.fixture(scope="module")
def tier(systemd_host: None) -> Iterator[Tier]:
    out = ROOT / "systemd-out"
    out.mkdir(exist_ok=True)
    for old in out.glob("candump-*.log"):
        old.unlink()
    t0 = time.monotonic()
    times = _install(out)
    t_fit = time.monotonic()
    fitted = _fit_calibration(out)
    times["calibrate fit (as root)"] = time.monotonic() - t_fit
    for step, s in times.items():
        FIGURES.add(f"install: {step}", round(s, 1), f"{s:.1f} s")
    prebuilt = _prebuilt_venv()
    if prebuilt is not None:
        FIGURES.add("install: venv + pip", 0, "on the host", f"{prebuilt} (make test-systemd)")
    cfg = load_config(CONFIG)
    # the vehicle's CAN interface (a vcan here); systemd-networkd brings it up
    run(["ip", "link", "add", "dev", CAN, "type", "vcan"])
    tier = Tier(out, cfg, load_database(), Journal(), None, fitted_text=fitted)
    try:
        # README: systemctl daemon-reload && systemctl enable --now systemd-networkd semiactive,
        # in two steps: the vehicle node needs can0 up (networkd) before the daemon starts
        _relax_start_timeout()
        run(["systemctl", "daemon-reload"])
        run(["systemctl", "enable", "--now", "systemd-networkd"], timeout=START_WAIT_S)
        wait_for("networkd bringing can0 up", _can0_up, 120)
        tier.candump = _candump(out / "candump-1.log")
        # the node first: with the sync trigger the daemon's watchdog is fed only by its SYNCs
        _start_node(tier)
        wait_for(
            "the vehicle node's SYNC on can0",
            lambda: any(f.can_id == SYNC_ID for f in tier.frames()) or tier.node_exited(),
            600,
        )
        assert not tier.node_exited(), _node_err(tier)
        request = mono_us()
        tier.marks["start_request_us"] = request
        run(["systemctl", "enable", "--now", UNIT], timeout=START_WAIT_S)
        FIGURES.add(
            "install: total", round(time.monotonic() - t0, 1), f"{time.monotonic() - t0:.1f} s"
        )
        yield tier
    finally:
        _stop_node(tier)
        if tier.candump is not None:
            tier.candump.stop()
        (out / "journal.txt").write_text(
            run(["journalctl", "-b", "--no-pager", "-o", "short-monotonic"], check=False).stdout
        )
        # the unit's own lines (daemon and PID 1 about it): what .ci/run prints on a failure
        unit_journal = ["journalctl", "-b", "-u", UNIT, "--no-pager", "-o", "short-monotonic"]
        (out / "journal-unit.txt").write_text(run(unit_journal, check=False).stdout)
        if not IN_VCAN_VM:  # a real machine: leave it as it was (the guest is thrown away)
            run(["systemctl", "disable", "--now", UNIT], check=False)
            for p in (UNIT_FILE, NETWORK_FILE, BIN, CONFIG, CALIBRATION):
                p.unlink(missing_ok=True)
            run(["systemctl", "daemon-reload"], check=False)
            run(["ip", "link", "del", CAN], check=False)
            run(["rm", "-rf", str(VENV)], check=False)


def test_1_start_ready_user_scheduling_active(tier: Tier) -> None:
    p = _wait_running(tier, 0, "first start")
    _record_start("first", p, tier.marks["start_request_us"])
    props = show("Type", "NRestarts", "Result", "WatchdogUSec", "NotifyAccess")
    assert props["Type"] == "notify" and props["NRestarts"] == "0" and props["Result"] == "success"
    pid = int(p["MainPID"])
    status = Path(f"/proc/{pid}/status").read_text()
    uid = int(re.search(r"(?m)^Uid:\s+(\d+)", status)[1])  # type: ignore[index]
    assert 61184 <= uid <= 65519, f"uid {uid} is not in systemd's DynamicUser range"
    name = run(["getent", "passwd", str(uid)]).stdout.split(":")[0]
    assert name == "semiactive"
    chrt = run(["chrt", "-p", str(pid)]).stdout
    assert "SCHED_FIFO" in chrt and re.search(r"priority: 40\b", chrt), chrt
    vmlck = int(re.search(r"(?m)^VmLck:\s+(\d+) kB", status)[1])  # type: ignore[index]
    assert vmlck > 0, "mlockall was not accepted"
    FIGURES.add(
        "start: user / scheduling",
        uid,
        f"{name} ({uid})",
        f"SCHED_FIFO 40, {vmlck // 1024} MiB locked",
    )
    # the vehicle node answers: sensors valid -> ACTIVE
    t = time.monotonic()
    mode = _wait_mode("ACTIVE")
    FIGURES.add(
        "start: READY -> ACTIVE",
        round(time.monotonic() - t, 1),
        f"{time.monotonic() - t:.1f} s",
        mode,
    )
    # watchdog fed while cycles run
    w0 = show_int("WatchdogTimestampMonotonic")
    time.sleep(3.0)
    w1 = show_int("WatchdogTimestampMonotonic")
    assert props["WatchdogUSec"] == "2s" and w1 > w0, (w0, w1)
    tier.journal.refresh()
    msgs = "\n".join(tier.journal.messages())
    assert "realtime mlockall: memory locked" in msgs
    assert "mode WAIT_SENSORS -> ACTIVE" in msgs


def test_1b_networkd_configured_can0_with_the_network_file(tier: Tier) -> None:
    ifindex = Path(f"/sys/class/net/{CAN}/ifindex").read_text().strip()
    state = Path(f"/run/systemd/netif/links/{ifindex}")
    text = wait_for(
        "networkd's link state for can0",
        lambda: (
            state.read_text()
            if state.exists() and "ADMIN_STATE=configured" in state.read_text()
            else None
        ),
        60,
    )
    assert f"NETWORK_FILE={NETWORK_FILE}" in text, text
    net = run(["journalctl", "-u", "systemd-networkd", "-b", "--no-pager", "-o", "cat"]).stdout
    assert f"{CAN}: Configuring with {NETWORK_FILE}" in net, net
    assert not re.search(r"(?i)80-can0\.network.*(unknown|invalid|ignoring)", net), net
    flags = run(["ip", "link", "show", CAN]).stdout
    assert re.search(r"<[^>]*\bUP\b", flags), flags  # networkd brought it up, not the test


def test_2_watchdog_kills_a_stopped_loop_and_the_amplifier_falls_back(tier: Tier) -> None:
    pid = int(show("MainPID")["MainPID"])
    stop_rt, stop_us = time.time(), mono_us()
    os.kill(pid, signal.SIGSTOP)
    p = _wait_running(tier, stop_us, "after the watchdog")
    assert int(p["MainPID"]) != pid and p["NRestarts"] == "1"
    tier.restarts = 1
    wd = tier.journal.wait(r"[Ww]atchdog timeout", stop_us, 30)
    tier.journal.wait(r"Failed with result 'watchdog'", stop_us, 30)
    kill_after = (t_us(wd) - stop_us) / 1e6
    limit = parse_usec(show("WatchdogUSec")["WatchdogUSec"])
    FIGURES.add(
        "watchdog: SIGSTOP -> killed",
        round(kill_after, 2),
        f"{kill_after:.1f} s",
        f"WatchdogSec {limit:g} s",
    )
    # the deadline runs from the last WATCHDOG=1 (sent every WatchdogSec/2), not from the stop
    assert 0 < kill_after <= limit + 3.0, kill_after
    _record_start("after watchdog", p, stop_us)
    _wait_mode("ACTIVE")
    time.sleep(2.0)  # some accepted commands of the new daemon on the bus
    # the amplifier side (candump of the node's AMPLIFIER_STATUS and the daemons' commands)
    frames = tier.frames()
    cmds = [f for f in frames if f.can_id == CMD_ID]
    amps = [f for f in frames if f.can_id == AMP_ID]
    before = [f for f in cmds if f.t < stop_rt]
    after = [f for f in cmds if f.t > stop_rt + 0.5]
    assert before and after, "no DAMPER_COMMAND frames around the stop"
    resumed = after[0].t
    gap = resumed - before[-1].t
    assert gap > limit, f"commands did not stop while the daemon was stopped (gap {gap:.2f} s)"
    during = [(_decode(tier.db, f), f) for f in amps if before[-1].t < f.t < resumed]
    timed_out = [s for s, _ in during if s["AMP_FaultCmdTimeout"] == 1]
    assert timed_out, "the amplifier never reported COMMAND_TIMEOUT while no commands came"
    expect = _fallback_current(tier.cfg)
    seq = [[s[f"AMP_Current{c}"] for c in ("FL", "FR", "RL", "RR")] for s in timed_out]
    currents = seq[-1]
    # the fallback duty on every channel: the coil currents settle at it (first order, 10 ms)
    assert currents == pytest.approx([expect] * 4, abs=0.1), seq
    later = [_decode(tier.db, f) for f in amps if f.t > resumed + 0.5]
    assert later and later[-1]["AMP_FaultCmdTimeout"] == 0, "no recovery on the new commands"
    FIGURES.add(
        "watchdog: amplifier fallback",
        round(expect, 2),
        f"{currents[0]:.2f} A",
        f"COMMAND_TIMEOUT in {len(timed_out)} status frames, commands absent {gap:.1f} s",
    )


def _calibration_log(out: Path) -> Path:
    """A calibration run of the simulated car (tests/unit's generator, 2 currents x 4 s), made
    by ``make test-systemd`` on the host beforehand, or here."""
    path = out / "calibration-run.mcap"
    if not path.exists():
        run([sys.executable, str(Path(__file__).with_name("calibration_log.py")), str(path)])
    return path


def _reload(tier: Tier, pattern: str, label: str) -> None:
    request = mono_us()
    t = time.monotonic()
    run(["systemctl", "reload", UNIT], timeout=300)
    wall = time.monotonic() - t
    done = tier.journal.wait(pattern, request, 300)
    hup = tier.journal.find(r"SIGHUP received", request)
    assert hup is not None
    to_hup, to_done = (t_us(hup) - request) / 1e6, (t_us(done) - request) / 1e6
    FIGURES.add(
        f"reload: {label}",
        round(to_done, 3),
        f"{to_done:.2f} s",
        f"request -> SIGHUP received {to_hup:.2f} s; systemctl returned after {wall:.2f} s",
    )


def _fit_calibration(out: Path) -> str:
    """``semiactive calibrate fit`` as root over the installed map: the file it writes keeps
    the replaced file's mode 0644 (calibration/atomic.py; before, 0600, which the DynamicUser
    service could not read). Returns the fitted map's text; the installed default goes back in
    place, so the service starts with it and phase 3's reload has a new map to pick up.

    Run before the service and the node start: in the guest the fit (~1 s of CPU on the host,
    most of it importing scipy) took ~8 min while the lockstep node and the daemon shared the
    one emulated CPU with it, and starved the node enough for a watchdog restart."""
    log = _calibration_log(out)
    default = CALIBRATION.read_text()
    args = [str(BIN), "calibrate", "fit", str(log), "--config", str(CONFIG)]
    fit = run([*args, "-o", str(CALIBRATION), "--min-coverage", "0.05", "--json"], timeout=900)
    assert json.loads(fit.stdout)["written"] is True
    mode = stat.S_IMODE(CALIBRATION.stat().st_mode)
    assert mode == 0o644, f"{CALIBRATION} is {mode:o}: the service user could not read it"
    fitted = CALIBRATION.read_text()
    assert fitted != default
    CALIBRATION.write_text(default)
    return fitted


GUEST_WATCHDOG_S = 10
GUEST_START_TIMEOUT_S = 120


def _guest_dropin(name: str, service_lines: str) -> None:
    """A drop-in for the unit, in the emulated guest only (its root is thrown away after)."""
    dropin = UNIT_FILE.parent / f"{UNIT}.d" / f"{name}.conf"
    dropin.parent.mkdir(parents=True, exist_ok=True)
    dropin.write_text(f"[Service]\n{service_lines}\n")


def _relax_start_timeout() -> None:
    """In the emulated guest only, before the first start: ``TimeoutStartSec=120s``. Exec ->
    READY is ~0.4 s on the development host, 7-13 s in the guest on an idle host, 27 s at load
    13 and over the unit's 30 s at load 17 (one run: ``start operation timed out``): the guest's
    share of a busy host, not the daemon. The figure still shows each start against the limit;
    on a real machine the unit's 30 s is asserted."""
    if not IN_VCAN_VM:
        return
    _guest_dropin("guest-start-timeout", f"TimeoutStartSec={GUEST_START_TIMEOUT_S}s")
    FIGURES.add(
        "guest: TimeoutStartSec",
        GUEST_START_TIMEOUT_S,
        f"{GUEST_START_TIMEOUT_S} s",
        "from the first start (unit 30 s): the guest's share of a loaded host",
    )


def _relax_watchdog() -> None:
    """In the emulated guest only, from phase 4's restart on (phases 2-3 ran with the unit's 2 s
    watchdog; phase 2 checked it): a drop-in with ``WatchdogSec=10s``. QEMU without hardware
    virtualisation stops the guest's only CPU for over a second when the host is busy (the
    guest kernel logs ``clocksource: Long readout interval``, 1.2 s in one run): the daemon's
    pings, every second, then miss the 2 s limit and the watchdog restarts a daemon that was
    running fine (one run: SIGABRT 5 s after the restart of phase 4, the reload of phase 5 then
    found the unit inactive). Never on a real machine."""
    if not IN_VCAN_VM:
        return
    _guest_dropin("guest-watchdog", f"WatchdogSec={GUEST_WATCHDOG_S}s")
    run(["systemctl", "daemon-reload"], timeout=300)  # in effect from the next start
    FIGURES.add(
        "guest: WatchdogSec",
        GUEST_WATCHDOG_S,
        f"{GUEST_WATCHDOG_S} s",
        "from phase 4's restart on (unit 2 s): the emulated CPU stalls > 1 s under host load",
    )


def test_3_reload_a_calibration_fitted_by_root_and_refuse_a_bad_one(tier: Tier) -> None:
    # the map fitted by root before the start (_fit_calibration), written over the running one
    CALIBRATION.write_text(tier.fitted_text)
    restarts = show("NRestarts")["NRestarts"]
    _reload(
        tier,
        rf"calibration reloaded: {CALIBRATION}, 2 currents 0\.\.2\.1 A",
        "fitted map, lockstep",
    )
    # a broken file: refused, the fitted map stays in use, the service runs on
    CALIBRATION.write_text("format: semiactive-damper-map\nversion: 1\nvelocity_grid: [oops\n")
    request = mono_us()
    run(["systemctl", "reload", UNIT], timeout=300)
    refused = tier.journal.wait(r"calibration reload refused", request, 300)
    assert f"keeping the map in use ({CALIBRATION}, 2 currents 0..2.1 A" in refused["MESSAGE"]
    p = show("ActiveState", "NRestarts", "StatusText")
    assert p["ActiveState"] == "active" and p["NRestarts"] == restarts
    assert p["StatusText"].startswith("ACTIVE"), p["StatusText"]
    CALIBRATION.write_text(tier.fitted_text)  # the next starts load it


RT_RUNTIME = Path("/proc/sys/kernel/sched_rt_runtime_us")
GUEST_RT_RUNTIME_US = 500_000


def _relax_rt_throttling(tier: Tier) -> None:
    """In the emulated guest only: real-time tasks get 50 % of each second instead of 95 %.

    The 1 kHz timer loop cannot keep up there and runs at SCHED_FIFO cycle after cycle; with
    the kernel's default (950 000 of 1 000 000 us) systemd, journald, systemctl and this test
    get 50 ms/s and every step of the phases below takes tens of seconds. The daemon stays
    overloaded either way (its log writer starves, a backlog builds up). Never on a real
    machine."""
    if IN_VCAN_VM and RT_RUNTIME.exists():
        tier.marks["rt_runtime_us"] = int(RT_RUNTIME.read_text())
        RT_RUNTIME.write_text(f"{GUEST_RT_RUNTIME_US}\n")
        FIGURES.add(
            "guest: sched_rt_runtime_us",
            GUEST_RT_RUNTIME_US,
            f"{GUEST_RT_RUNTIME_US}",
            f"from phase 4 on (default {tier.marks['rt_runtime_us']}): see _relax_rt_throttling",
        )


def test_4_sigkill_restarts_with_a_new_log_and_the_old_one_readable(tier: Tier) -> None:
    # from here the shipped trigger: timer at 1 kHz (the restart below reads it)
    CONFIG.write_text(_tier_config_text().replace("trigger: sync", "trigger: timer", 1))
    _relax_rt_throttling(tier)
    _relax_watchdog()
    path = _log_files()[-1]
    for _ in range(8):  # at least one complete 256 KiB chunk in the file before the crash
        if _readable_frames(path):
            break
        _flood(3000)
        time.sleep(1.0)
    before = _log_files()
    restarts = show_int("NRestarts")
    kill_us = mono_us()
    run(["systemctl", "kill", "-s", "SIGKILL", UNIT])
    kill_rt = time.time()  # after the kill has landed: no frame can be logged later
    _stop_node(tier)  # the vehicle node is not needed with the timer trigger
    p = _wait_running(tier, kill_us, "after SIGKILL")
    assert int(p["NRestarts"]) == restarts + 1
    if IN_VCAN_VM:
        assert show("WatchdogUSec")["WatchdogUSec"] == f"{GUEST_WATCHDOG_S}s"
    tier.journal.wait(r"status=9/KILL", kill_us, 60)
    tier.journal.wait(r"Failed with result 'signal'", kill_us, 60)
    _record_start("after SIGKILL (timer 1 kHz)", p, kill_us)
    new = wait_for("a new log file", lambda: [f for f in _log_files() if f not in before], 60)
    assert len(new) == 1
    old = before[-1]
    with pytest.raises(RecordingError):
        list(read_frames(old))  # it really was cut short: no summary, no footer
    frames = _readable_frames(old)
    assert frames, f"{old}: nothing readable after the crash"
    last = max(f.timestamp for f in frames)
    gap = kill_rt - last
    assert 0 <= gap < 600, gap
    FIGURES.add(
        "crash: old log readable",
        len(frames),
        f"{len(frames)} frames",
        f"up to {gap:.1f} s before the SIGKILL (the last complete 256 KiB chunk)",
    )
    if tier.node_stats:
        fb = tier.node_stats.get("fallback_intervals", [])
        FIGURES.add(
            "node: amplifier fallback intervals", len(fb), str(len(fb)), f"simulated time: {fb[:3]}"
        )


def test_5_reload_under_the_1khz_timer_load(tier: Tier) -> None:
    time.sleep(5.0)
    _reload(tier, rf"calibration reloaded: {CALIBRATION}", "timer 1 kHz (issue's case)")


def _close_figures(tier: Tier, after_us: int, label: str) -> dict[str, float]:
    closed = tier.journal.wait(r"log closed in", after_us, 120)
    m = re.search(
        r"log closed in ([\d.]+) s: (\d+) records written, (\d+) dropped \((\d+) still queued",
        closed["MESSAGE"],
    )
    assert m, closed["MESSAGE"]
    close_s, written, dropped, at_close = float(m[1]), int(m[2]), int(m[3]), int(m[4])
    FIGURES.add(
        f"stop: {label}: log close",
        close_s,
        f"{close_s:.2f} s",
        f"{written} written, {dropped} dropped ({at_close} of them queued at stop)",
    )
    FIGURES.data[f"stop: {label}: dropped"] = dropped
    FIGURES.data[f"stop: {label}: dropped at close"] = at_close
    FIGURES.data[f"stop: {label}: written"] = written
    assert close_s < tier.cfg.logging.close_timeout + 5.0
    return {"close_s": close_s, "dropped": dropped}


def _stop_figures(tier: Tier, request_us: int, label: str) -> float:
    p = show(
        "Result",
        "ExecMainCode",
        "ExecMainStatus",
        "ExecMainExitTimestampMonotonic",
        "TimeoutStopUSec",
    )
    assert p["Result"] == "success", p
    assert p["ExecMainCode"] == "1" and p["ExecMainStatus"] == "0", p  # exited, status 0
    took = (int(p["ExecMainExitTimestampMonotonic"]) - request_us) / 1e6
    timeout = parse_usec(p["TimeoutStopUSec"])
    tier.journal.refresh()
    sigterm = tier.journal.find(r"SIGTERM received", request_us)
    note = f"request -> exit (TimeoutStopSec {timeout:g} s)"
    if sigterm is not None:
        note += f"; request -> SIGTERM received {(t_us(sigterm) - request_us) / 1e6:.2f} s"
    FIGURES.add(f"stop: {label}", round(took, 2), f"{took:.2f} s", note)
    assert 0 < took < timeout
    return took


def test_6_can0_gone_stops_the_unit_and_back_starts_it(tier: Tier) -> None:
    time.sleep(5.0)  # a backlog builds up: the cycle thread starves the log writer here
    restarts = show_int("NRestarts")
    request = mono_us()
    run(["ip", "link", "del", CAN])

    def stopped() -> dict[str, str] | None:
        p = show("ActiveState", "SubState")
        return p if p["ActiveState"] in ("inactive", "failed") else None

    wait_for(f"{UNIT} stopped after can0 disappeared", stopped, 120)
    tier.journal.refresh()
    assert tier.journal.find(r"SIGTERM received", request), "BindsTo did not stop the daemon"
    _stop_figures(tier, request, "can0 deleted (BindsTo)")
    _close_figures(tier, request, "can0 deleted")
    assert show_int("NRestarts") == restarts  # a clean stop, not a failure: no restart
    request = mono_us()
    run(["ip", "link", "add", "dev", CAN, "type", "vcan"])
    wait_for("networkd bringing the new can0 up", _can0_up, 120)
    tier.new_candump("candump-2.log")
    p = _wait_running(tier, request, "can0 back")
    _record_start("can0 back (WantedBy= the device)", p, request)
    ifindex = Path(f"/sys/class/net/{CAN}/ifindex").read_text().strip()
    state = Path(f"/run/systemd/netif/links/{ifindex}")
    wait_for(
        "networkd configuring the new can0",
        lambda: state.exists() and "ADMIN_STATE=configured" in state.read_text(),
        60,
    )


def test_7_stop_sends_failsafe_exits_0_and_closes_the_log_fast(tier: Tier) -> None:
    time.sleep(8.0)  # cycles for a while: a log backlog again
    path = _log_files()[-1]
    request = mono_us()
    t = time.monotonic()
    run(["systemctl", "stop", UNIT], timeout=120)
    wall = time.monotonic() - t
    took = _stop_figures(tier, request, "systemctl stop, timer 1 kHz")
    figs = _close_figures(tier, request, "systemctl stop")
    FIGURES.data["stop: systemctl stop wall"] = round(wall, 2)
    summary = tier.journal.wait(r"^semiactive run: \d+ cycles", request, 60)["MESSAGE"]
    assert "closed in" in summary and "dropped" in summary, summary
    # the failsafe command is on the bus, before the exit
    exit_rt = _realtime_of(show_int("ExecMainExitTimestampMonotonic"))
    time.sleep(0.5)
    cmds = [f for f in tier.frames() if f.can_id == CMD_ID]
    assert cmds, "candump saw no command frames"
    last = cmds[-1]
    s = _decode(tier.db, last)
    assert s["CMD_Mode"] == ControllerMode.FAILSAFE, s
    fs_duty = tier.cfg.safety.failsafe_current / tier.cfg.amplifier.max_current
    duties = [s[f"CMD_Duty{c}"] for c in ("FL", "FR", "RL", "RR")]
    assert duties == pytest.approx([fs_duty] * 4, abs=0.002), duties
    assert last.t <= exit_rt + 0.05, (last.t, exit_rt)
    FIGURES.add(
        "stop: failsafe frame before exit",
        round(exit_rt - last.t, 3),
        f"{exit_rt - last.t:.3f} s",
        f"mode FAILSAFE, duty {duties[0]:.3f} on all corners",
    )
    # the log file is complete (summary, footer) and ends with the stop events
    kinds = [e["kind"] for e in read_events(path)]
    assert "stop" in kinds
    assert took < 10.0 and figs["close_s"] < tier.cfg.logging.close_timeout + 5.0
