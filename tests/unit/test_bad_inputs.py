"""Issue 14 item 5 and its "Done when": every subcommand on malformed input (missing files,
directories, empty files, binary garbage, deep nesting, duplicate keys, wrong types, huge
numbers, inf/nan, unwritable outputs, unusable buses) exits 2 with ONE line naming the problem,
never a traceback, and leaves no output behind.

Table-driven: each case names the files it needs (made in a fresh directory, the working
directory of the run), the command line, words the error line must contain and the outputs
that must not exist afterwards. The CLI runs in-process (``semiactive.cli.main``); a few cases
run as a subprocess to see exactly what a user sees.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

import semiactive
from semiactive.cli import main

ROOT = Path(__file__).resolve().parents[2]
STS_TEXT = (ROOT / "config" / "sts.yaml").read_text()
DBC_TEXT = (ROOT / "dbc" / "semiactive.dbc").read_text()
BUMP_TEXT = (ROOT / "scenarios" / "bump.yaml").read_text()
DEEP = "vehicle: " + "[" * 1000 + "]" * 1000 + "\n"
GARBAGE = bytes(range(256)) * 8


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def _sts(old: str, new: str) -> str:
    return _edit(STS_TEXT, old, new)


def _bump(old: str, new: str) -> str:
    return _edit(BUMP_TEXT, old, new)


CAMPAIGN_TEXT = (ROOT / "campaigns" / "robustness.yaml").read_text()


def _campaign(old: str, new: str) -> str:
    return _edit(CAMPAIGN_TEXT, old, new)


HEAVE = "IMU_HeaveAccel : 12|16@1- (0.002,0) [-50|50]"
CONFIG_WITH_DBC = STS_TEXT.replace("dbc: builtin:semiactive", "dbc: matrix.dbc")


@dataclass(frozen=True)
class Case:
    id: str
    argv: list[str]
    words: str
    """Must appear in the error line (the problem, named)."""
    files: dict[str, str | bytes] = field(default_factory=dict)
    absent: tuple[str, ...] = ()
    """Outputs that must not exist after the refusal."""


def _files(**kw: str | bytes) -> dict[str, str | bytes]:
    return {k.replace("__", "."): v for k, v in kw.items()}


CASES: list[Case] = [
    # --- config files, through every command that reads one --------------------------------
    Case(
        "config deep nesting",
        ["run", "--check", "--config", "c.yaml"],
        "nesting depth",
        _files(c__yaml=DEEP),
    ),
    Case(
        "config check deep",
        ["config", "check", "c.yaml"],
        "c.yaml: invalid YAML",
        _files(c__yaml=DEEP),
    ),
    Case(
        "config duplicate key",
        ["run", "--check", "--config", "c.yaml"],
        "duplicate key 'rate_hz'",
        _files(c__yaml=_sts("  rate_hz: 1000\n", "  rate_hz: 1000\n  rate_hz: 100\n")),
    ),
    Case(
        "config binary garbage",
        ["run", "--check", "--config", "c.yaml"],
        "not UTF-8 text",
        _files(c__yaml=GARBAGE),
    ),
    Case(
        "config empty",
        ["run", "--check", "--config", "c.yaml"],
        "expected a mapping",
        _files(c__yaml=""),
    ),
    Case("config is a directory", ["run", "--check", "--config", "."], "is a directory"),
    Case("config missing", ["run", "--check", "--config", "nope.yaml"], "file not found"),
    Case(
        "config 5 MB",
        ["run", "--check", "--config", "c.yaml"],
        "larger than the 1 MiB limit",
        _files(c__yaml=STS_TEXT + ("#" + "x" * 1023 + "\n") * 5 * 1024),
    ),
    Case(
        "config alias bomb",
        ["config", "check", "c.yaml"],
        "aliases expanded",
        _files(
            c__yaml="a0: &a0 ["
            + ",".join(["1"] * 10)
            + "]\n"
            + "".join(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 10) + "]\n" for i in range(1, 9))
        ),
    ),
    Case(
        "cpu_affinity [-1]",
        ["run", "--check", "--config", "c.yaml"],
        "realtime.cpu_affinity.0",
        _files(c__yaml=_sts("  gc_freeze: true", "  cpu_affinity: [-1]\n  gc_freeze: true")),
    ),
    Case(
        "rate_hz 1e-300",
        ["run", "--check", "--config", "c.yaml"],
        "Nyquist",
        _files(c__yaml=_sts("rate_hz: 1000", "rate_hz: 1e-300")),
    ),
    Case(
        "rate_hz 1e12",
        ["run", "--check", "--config", "c.yaml"],
        "controller.rate_hz: 1e+12 Hz: not even an empty CAN frame",
        _files(c__yaml=_sts("rate_hz: 1000", "rate_hz: 1e12")),
    ),
    Case(
        "highpass_hz 1e9",
        ["run", "--check", "--config", "c.yaml"],
        "controller.estimator.highpass_hz: 1e+09 Hz must be below Nyquist",
        _files(c__yaml=_sts("highpass_hz: 0.5", "highpass_hz: 1e9")),
    ),
    Case(
        "rate_hz true",
        ["run", "--check", "--config", "c.yaml"],
        "controller.rate_hz: must be a number, not true",
        _files(c__yaml=_sts("rate_hz: 1000", "rate_hz: true")),
    ),
    Case(
        "fd 1",
        ["run", "--check", "--config", "c.yaml"],
        "bus.fd: must be true or false",
        _files(c__yaml=_sts("fd: false", "fd: 1")),
    ),
    Case(
        "failsafe 9 A",
        ["run", "--check", "--config", "c.yaml"],
        "safety.failsafe_current: 9 A is outside the amplifier's range",
        _files(c__yaml=_sts("failsafe_current: 2.0", "failsafe_current: 9.0")),
    ),
    Case(
        "rate beyond the bus",
        ["run", "--check", "--config", "c.yaml"],
        "of the 1000000 bit/s bus",
        _files(c__yaml=_sts("rate_hz: 1000", "rate_hz: 9000")),
    ),
    Case(
        "rotate_bytes 1",
        ["run", "--check", "--config", "c.yaml"],
        "logging.rotate_bytes",
        _files(c__yaml=_sts("rotate_bytes: 268435456", "rotate_bytes: 1")),
    ),
    Case(
        "sim run config deep",
        ["sim", "run", "--scenario", "bump", "--config", "c.yaml"],
        "nesting depth",
        _files(c__yaml=DEEP),
    ),
    Case(
        "analyze fallback deep",
        ["analyze", "fallback", "--config", "c.yaml"],
        "nesting depth",
        _files(c__yaml=DEEP),
    ),
    # --- the bus ----------------------------------------------------------------------------
    Case(
        "run --bus kvaser:0",
        ["run", "--config", "c.yaml", "--bus", "kvaser:0", "--no-log", "--duration", "0.1"],
        "cannot open CAN bus kvaser:0",
        _files(c__yaml=STS_TEXT),
    ),
    Case(
        "run --bus nope:0",
        ["run", "--check", "--config", "c.yaml", "--bus", "nope:0"],
        "unknown python-can interface 'nope'",
        _files(c__yaml=STS_TEXT),
    ),
    Case(
        "sim node --bus kvaser:0",
        ["sim", "node", "--scenario", "bump", "--bus", "kvaser:0", "--duration", "0.1"],
        "cannot open CAN bus kvaser:0",
    ),
    Case(
        "run --log-dir a file",
        [
            "run",
            "--config",
            "c.yaml",
            "--bus",
            "virtual:bad-inputs",
            "--log-dir",
            "afile",
            "--duration",
            "0.1",
        ],
        "cannot write logs to afile",
        _files(c__yaml=STS_TEXT, afile="x"),
    ),
    # --- scenarios --------------------------------------------------------------------------
    Case(
        "scenario deep",
        ["sim", "run", "--scenario", "s.yaml"],
        "nesting depth",
        _files(s__yaml=DEEP),
    ),
    Case(
        "scenario speed .inf",
        ["sim", "run", "--scenario", "s.yaml"],
        "speed: must be a finite number",
        _files(s__yaml=_bump("speed: 10.0", "speed: .inf")),
    ),
    Case(
        "scenario duration 1e9",
        ["sim", "run", "--scenario", "s.yaml"],
        "more than 3600 s",
        _files(s__yaml=_bump("duration: 3.0", "duration: 1e9")),
    ),
    Case(
        "scenario speed 1e300 over the road",
        ["sim", "run", "--scenario", "s.yaml"],
        "profile points",
        _files(
            s__yaml=_bump("duration: 3.0", "duration: 3000.0").replace(
                "length: 30.0", "length: 1.0e+300"
            )
        ),
    ),
    Case(
        "scenario duplicate key",
        ["sim", "run", "--scenario", "s.yaml"],
        "duplicate key 'speed'",
        _files(s__yaml=_bump("speed: 10.0", "speed: 10.0\nspeed: 1")),
    ),
    Case(
        "scenario seed true",
        ["sim", "run", "--scenario", "s.yaml"],
        "seed: must be a number, not true",
        _files(s__yaml=_bump("seed: 1", "seed: true")),
    ),
    Case(
        "hil run scenario deep",
        ["hil", "run", "--scenario", "s.yaml", "--out", "out"],
        "nesting depth",
        _files(s__yaml=DEEP),
        absent=("out",),
    ),
    Case(
        "sim compare scenario nan",
        ["sim", "compare", "--scenario", "s.yaml", "--out", "out"],
        "finite",
        _files(s__yaml=_bump("speed: 10.0", "speed: .nan")),
        absent=("out",),
    ),
    # --- calibration plans, maps and campaigns ----------------------------------------------
    Case(
        "calibrate plan config deep",
        ["calibrate", "plan", "--config", "c.yaml", "-o", "p.yaml"],
        "nesting depth",
        _files(c__yaml=DEEP),
        absent=("p.yaml",),
    ),
    Case(
        "calibrate plan unwritable",
        ["calibrate", "plan", "-o", "/proc/nope/p.yaml"],
        "does not exist",
    ),
    Case(
        "calibrate plan 4e9 currents",
        ["calibrate", "plan", "--currents", "0:4.2:1e-9", "-o", "p.yaml"],
        "4200000001 currents, more than 200",
        absent=("p.yaml",),
    ),
    Case(
        "calibrate plan step of 1e300 s",
        ["calibrate", "plan", "--seconds", "1e300", "-o", "p.yaml"],
        "--seconds 1e+300: a step longer than 3600 s",
        absent=("p.yaml",),
    ),
    Case(
        "analyze pareto 1e9 points",
        ["analyze", "pareto", "--points", "1000000000", "--out", "fronts"],
        "--points must be at most 10000",
        absent=("fronts",),
    ),
    Case(
        "analyze sweep --out /proc/nope",
        ["analyze", "sweep", "--out", "/proc/nope"],
        "--out /proc/nope: cannot create the directory",
    ),
    Case(
        "analyze pareto --out /proc/nope",
        ["analyze", "pareto", "--points", "3", "--out", "/proc/nope"],
        "--out /proc/nope: cannot create the directory",
    ),
    Case(
        "damper map deep",
        ["calibrate", "plot", "m.yaml", "--out", "plots"],
        "nesting depth",
        _files(m__yaml=DEEP),
        absent=("plots",),
    ),
    Case(
        "damper map duplicate key",
        ["calibrate", "diff", "m.yaml", "builtin:default"],
        "duplicate key 'format'",
        _files(m__yaml="format: a\nformat: b\n"),
    ),
    Case(
        "campaign deep",
        ["sim", "campaign", "plan", "k.yaml"],
        "nesting depth",
        _files(k__yaml=DEEP),
    ),
    Case(
        "calibrate fit garbage mcap",
        ["calibrate", "fit", "r.mcap", "--config", "c.yaml", "-o", "m.yaml"],
        "not an MCAP file",
        _files(r__mcap=GARBAGE, c__yaml=STS_TEXT),
        absent=("m.yaml",),
    ),
    Case(
        "calibrate fit a FIFO",
        ["calibrate", "fit", "fifo.mcap", "--config", "c.yaml", "-o", "m.yaml"],
        "not a regular file",
        _files(c__yaml=STS_TEXT),
        absent=("m.yaml",),
    ),
    Case(
        "campaign seed range of 1e18",
        ["sim", "campaign", "plan", "k.yaml"],
        "jobs.1.seed: more than 1000000 values",
        _files(
            k__yaml=_campaign(
                "seed: {start: 1, stop: 6}", "seed: {start: 1, stop: 1000000000000000000}"
            )
        ),
    ),
    Case(
        "campaign 1e12 seeds",
        ["sim", "campaign", "plan", "k.yaml"],
        "seeds: more than 1000000 seeds",
        _files(k__yaml=_campaign("seeds: 6", "seeds: 1e12")),
    ),
    Case(
        "campaign seeds true",
        ["sim", "campaign", "plan", "k.yaml"],
        "jobs.0.seeds: must be a number, not true",
        _files(k__yaml=_campaign("seeds: 6", "seeds: true")),
    ),
    Case(
        "campaign setting true",
        ["sim", "campaign", "plan", "k.yaml"],
        "setting: item 0: must be a number, not true",
        _files(k__yaml=_campaign("setting: [1.0, 1.35, 2.0]", "setting: [true]")),
    ),
    Case(
        "campaign mass scale 1e300",
        ["sim", "campaign", "plan", "k.yaml"],
        "sprung_mass_scale: must be within 0.01..100",
        _files(
            k__yaml=_campaign("sprung_mass_scale: [0.8, 1.0, 1.2]", "sprung_mass_scale: [1.0e+300]")
        ),
    ),
    Case(
        "sim front 1e12 seeds",
        ["sim", "front", "--scenario", "bump", "--seeds", "1000000000000"],
        "more than 1000000 seeds",
    ),
    Case(
        "sim front mass scale 1e-300",
        ["sim", "front", "--scenario", "bump", "--seeds", "1", "--mass-scale", "1e-300"],
        "must be within 0.01..100",
    ),
    # --- DBC edits --------------------------------------------------------------------------
    Case(
        "DBC max 1e999",
        ["dbc", "check", "--dbc", "matrix.dbc"],
        "IMU_HeaveAccel: maximum must be a finite number",
        _files(matrix__dbc=_edit(DBC_TEXT, HEAVE, HEAVE.replace("[-50|50]", "[-50|1e999]"))),
    ),
    Case(
        "DBC offset 1e999",
        ["run", "--check", "--config", "c.yaml"],
        "IMU_HeaveAccel: offset must be a finite number",
        _files(
            c__yaml=CONFIG_WITH_DBC,
            matrix__dbc=_edit(DBC_TEXT, HEAVE, HEAVE.replace("(0.002,0)", "(0.002,1e999)")),
        ),
    ),
    Case(
        "DBC string E2EDataId",
        ["dbc", "check", "--dbc", "matrix.dbc"],
        "message IMU: E2EDataId must be a whole number (got 'abc')",
        _files(
            matrix__dbc=DBC_TEXT.replace('"E2EDataId" INT 0 65535;', '"E2EDataId" STRING ;')
            .replace('BA_DEF_DEF_  "E2EDataId" 0;', 'BA_DEF_DEF_  "E2EDataId" "";')
            .replace('BA_ "E2EDataId" BO_ 48 6704;', 'BA_ "E2EDataId" BO_ 48 "abc";')
        ),
    ),
    Case(
        "DBC binary garbage",
        ["dbc", "check", "--dbc", "matrix.dbc"],
        "not a usable DBC",
        _files(matrix__dbc=GARBAGE),
    ),
    Case("dbc busload --limit nan", ["dbc", "busload", "--limit", "nan"], "finite number"),
    # --- HIL outputs ------------------------------------------------------------------------
    Case(
        "hil run --out a file",
        ["hil", "run", "--scenario", "bump", "--controllers", "passive", "--out", "afile"],
        "--out afile: is a file",
        _files(afile="x"),
    ),
    Case(
        "hil run --out /proc/nope",
        ["hil", "run", "--scenario", "bump", "--controllers", "passive", "--out", "/proc/nope"],
        "--out /proc/nope: cannot create the directory",
    ),
    Case(
        "hil demo --out a file",
        ["hil", "demo", "--bus", "virtual", "--out", "afile"],
        "--out afile: is a file",
        _files(afile="x"),
    ),
    Case(
        "hil run unknown controller",
        ["hil", "run", "--scenario", "bump", "--controllers", "nope", "--out", "out"],
        "unknown controller 'nope'",
        absent=("out",),
    ),
]


def _make(tmp: Path, files: dict[str, str | bytes]) -> None:
    for name, content in files.items():
        p = tmp / name
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_and_exit_2(
    case: Case, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    _make(tmp_path, case.files)
    if "fifo.mcap" in case.argv:
        os.mkfifo(tmp_path / "fifo.mcap")
    before = set(os.listdir(tmp_path))
    try:
        rc = main(case.argv)
    except SystemExit as exc:  # argparse's own refusals
        rc = exc.code  # type: ignore[assignment]
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("usage:")]
    assert rc == 2, err
    assert "Traceback" not in err
    assert lines, "no error message"
    assert lines[-1].startswith("semiactive"), err
    assert case.words in lines[-1], err
    assert len([ln for ln in lines if "error" in ln]) == 1, err
    for name in case.absent:
        assert not (tmp_path / name).exists(), f"{name} left behind"
    assert set(os.listdir(tmp_path)) == before, "a file was created next to the inputs"


def test_every_help_page_renders(capsys: pytest.CaptureFixture[str]) -> None:
    """`--help` of every subcommand, found by walking the parser (hil run's had a bare %)."""
    import argparse

    from semiactive.cli import build_parser

    def leaves(p: argparse.ArgumentParser, path: list[str]) -> list[list[str]]:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            return [path]
        return [
            leaf
            for a in subs
            for name, sp in a.choices.items()
            for leaf in leaves(sp, [*path, name])
        ]

    commands = leaves(build_parser(), [])
    assert ["hil", "run"] in commands and len(commands) > 20
    for path in commands:
        with pytest.raises(SystemExit) as info:
            main([*path, "--help"])
        assert info.value.code == 0, path
        assert "usage: semiactive" in capsys.readouterr().out, path


@pytest.mark.parametrize(
    "argv",
    [
        ["hil", "run", "--help"],
        ["run", "--check", "--config", "deep.yaml"],
        ["sim", "run", "--scenario", "deep.yaml"],
    ],
    ids=["hil run --help", "run --check deep config", "sim run deep scenario"],
)
def test_as_a_user_sees_it(tmp_path: Path, argv: list[str]) -> None:
    """A real process: exit status and stderr exactly as a shell gets them."""
    (tmp_path / "deep.yaml").write_text(DEEP)
    proc = subprocess.run(
        [sys.executable, "-m", "semiactive.cli", *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "Traceback" not in proc.stderr
    if argv[-1] == "--help":
        assert proc.returncode == 0 and "%" in proc.stdout
    else:
        assert proc.returncode == 2
        assert proc.stderr.strip().splitlines() == [
            "semiactive: error: deep.yaml: invalid YAML at line 1, column 1009: "
            "exceeded maximum nesting depth"
        ]


def test_scenario_case_files_are_otherwise_valid(tmp_path: Path) -> None:
    """The scenario edits above break only what they name: the base file loads."""
    from semiactive.hil_sim.scenario import parse_scenario

    assert parse_scenario(yaml.safe_load(BUMP_TEXT)).speed == 10.0


# ---- special files (issue 25) --------------------------------------------------------------
# Every special file is made in the test's temporary directory (os.mkfifo, os.mknod of a copy
# of a device: char 1:5 reads like /dev/zero, char 1:7 is /dev/full); nothing under /dev is
# touched. Each command runs under a timeout so that a regression fails instead of hanging.

ZERO_DEV = (1, 5)
FULL_DEV = (1, 7)


def make_special(path: Path, kind: str) -> Path:
    """A FIFO, a /dev/zero-like or /dev/full-like character device, or a Unix socket at
    ``path`` (skips the test where the kernel refuses mknod)."""
    import socket
    import stat as st

    if kind == "fifo":
        os.mkfifo(path)
    elif kind in ("zero", "full"):
        major, minor = ZERO_DEV if kind == "zero" else FULL_DEV
        try:
            os.mknod(path, 0o666 | st.S_IFCHR, os.makedev(major, minor))
        except PermissionError:
            pytest.skip("mknod of a character device needs CAP_MKNOD")
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(path))
        s.close()
    else:
        raise ValueError(kind)
    return path


def run_bounded(argv: list[str], cwd: Path, timeout: float = 30.0) -> tuple[int, str, str]:
    """The CLI as a subprocess, killed after ``timeout`` s (a hang is a failure)."""
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from semiactive.cli import main; sys.exit(main())",
            *argv,
        ],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        # the package this test imported (also when run against another checkout)
        env={**os.environ, "PYTHONPATH": str(Path(semiactive.__file__).resolve().parents[1])},
    )
    return proc.returncode, proc.stdout, proc.stderr


SPECIAL_KINDS = ("fifo", "zero", "full", "socket")
STS = str(ROOT / "config" / "sts.yaml")
CAMPAIGN = str(ROOT / "campaigns" / "robustness.yaml")
LOG = str(ROOT / "tests" / "data" / "replay_lockstep.mcap")

OUTPUT_COMMANDS: dict[tuple[str, str], list[str]] = {
    # (command, output option) -> the rest of a command line that would run
    ("run", "--log-dir"): ["--config", STS, "--bus", "virtual:special", "--duration", "0.1"],
    ("sim compare", "--out"): ["--scenario", "bump"],
    ("sim campaign run", "--out"): [CAMPAIGN],
    ("sim campaign report", "--out"): ["."],
    ("sim front", "--store"): ["--scenario", "bump", "--seeds", "1"],
    ("sim front", "--out"): ["--scenario", "bump", "--seeds", "1"],
    ("hil run", "--out"): ["--scenario", "bump", "--controllers", "passive"],
    ("hil demo", "--out"): ["--bus", "virtual"],
    ("calibrate plan", "-o"): [],
    ("calibrate fit", "-o"): [LOG, "--config", STS, "--force"],
    ("calibrate plot", "--out"): ["builtin:default"],
    ("calibrate diff", "--out"): ["builtin:default", "builtin:default"],
    ("analyze sweep", "--out"): [],
    ("analyze pareto", "--out"): ["--points", "3"],
    ("replay", "--out"): [LOG],
    ("log export", "--out"): [LOG, "--format", "candump", "--force"],
    ("log layout", "-o"): ["--force"],
    ("sim suite", "--store"): ["--roads", "bump-0.04x1.0-20", "--seeds", "1"],
    ("sim suite", "--out"): ["--roads", "bump-0.04x1.0-20", "--seeds", "1"],
}


def _output_options() -> list[tuple[str, str]]:
    """(command, first option string) of every option in cli.OUTPUT_DESTS, by a parser walk."""
    import argparse

    from semiactive.cli import OUTPUT_DESTS, build_parser

    found: list[tuple[str, str]] = []

    def walk(p: argparse.ArgumentParser, path: list[str]) -> None:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        for a in subs:
            for name, sp in a.choices.items():
                walk(sp, [*path, name])
        if not subs:
            for action in p._actions:
                if action.dest in OUTPUT_DESTS:
                    found.append((" ".join(path), action.option_strings[0]))

    walk(build_parser(), [])
    return found


def test_the_table_covers_every_output_option() -> None:
    assert sorted(_output_options()) == sorted(OUTPUT_COMMANDS)


def _kind(path: Path) -> int:
    import stat as st

    return st.S_IFMT(os.lstat(path).st_mode)


@pytest.mark.parametrize("kind", SPECIAL_KINDS)
@pytest.mark.parametrize(
    "command", list(OUTPUT_COMMANDS), ids=[f"{c} {o}" for c, o in OUTPUT_COMMANDS]
)
def test_no_subcommand_replaces_a_non_regular_file(
    command: tuple[str, str],
    kind: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Issue 25 item 1: ``calibrate plan -o <char device>`` said "wrote plan" and left a
    regular file where the device node was. Every output option, every special file kind:
    one line, exit 2, the special file as it was."""
    monkeypatch.chdir(tmp_path)
    target = make_special(tmp_path / "target", kind)
    before = _kind(target)
    name, option = command
    rc = main([*name.split(), *OUTPUT_COMMANDS[command], option, str(target)])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "refusing to replace a file that is not a regular file" in lines[0], err
    assert _kind(target) == before
    assert sorted(os.listdir(tmp_path)) == ["target"]


@pytest.mark.parametrize("kind", SPECIAL_KINDS)
def test_the_atomic_writer_itself_refuses_a_non_regular_target(kind: str, tmp_path: Path) -> None:
    """The check is in semiactive.atomic, so a file a command writes into its output directory
    (not named on the command line) is covered too; a symlink to a device is the device."""
    from semiactive.atomic import OutputNotRegularError, write_text_atomic

    target = make_special(tmp_path / "fig5_5.png", kind)
    link = tmp_path / "link.png"
    link.symlink_to(target)
    before = _kind(target)
    for path in (target, link):
        with pytest.raises(OutputNotRegularError, match=r"is (a FIFO|a character device|a sock)"):
            write_text_atomic(path, "plot")
    assert _kind(target) == before and link.is_symlink()
    assert sorted(os.listdir(tmp_path)) == ["fig5_5.png", "link.png"]


def test_standard_output_where_documented(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``log layout`` writes to standard output by default and with ``-o -`` (on main ``-o -``
    wrote a file named ``-``); no other output option takes ``-``."""
    monkeypatch.chdir(tmp_path)
    assert main_within(["log", "layout", "-o", "-"]) == 0
    assert capsys.readouterr().out.startswith("{") and os.listdir(tmp_path) == []


def test_a_device_inside_an_output_directory_is_not_replaced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "plots"
    out.mkdir()
    diff = make_special(out / "diff.png", "zero")
    before = _kind(diff)
    rc = main(["calibrate", "diff", "builtin:default", "builtin:default", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "diff.png: is a character device; refusing to replace" in err, err
    assert _kind(diff) == before and not diff.is_file()


# ---- special files as the SecOC key and freshness files (issue 25 item 3) -------------------


def _secure_config(tmp_path: Path, **security: str) -> Path:
    from test_keystore import KEY_HEX, _config, _key_file

    if "key_file" not in security:
        _key_file(tmp_path, KEY_HEX.encode())
        security["key_file"] = "k.key"
    return _config(tmp_path, {"authenticate": ["IMU", "DAMPER_COMMAND"], **security})


@pytest.mark.parametrize("kind", ["fifo", "zero"])
@pytest.mark.parametrize("which", ["key_file", "freshness_file"])
def test_special_key_and_freshness_files_are_one_line_not_a_hang(
    which: str, kind: str, tmp_path: Path
) -> None:
    """On main a FIFO hung ``run --check`` (key: in open(); freshness: in read_text), and a
    /dev/zero copy as the freshness file took 14 GB then a MemoryError traceback."""
    make_special(tmp_path / "special", kind)
    cfg = _secure_config(tmp_path, **{which: "special"})
    rc, _out, err = run_bounded(["run", "--check", "--config", str(cfg)], tmp_path, timeout=60)
    assert rc == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    expected = "a FIFO" if kind == "fifo" else "a character device"
    assert f"special: is {expected}, expected" in err, err


def test_an_oversized_freshness_file_is_a_warning_not_a_read_of_all_of_it(tmp_path: Path) -> None:
    from semiactive.daemon.freshness import MAX_STATE_BYTES, FreshnessState, load_state

    big = tmp_path / "f.json"
    big.write_bytes(b" " * (MAX_STATE_BYTES + 1))
    state, warning = load_state(big)
    assert state == FreshnessState() and "larger than the" in warning and "\n" not in warning


# ---- special files as recordings, DBCs and candump files (issue 25 items 4 and 9) -----------


class Hang(Exception):
    """A command ran past its deadline (on main: ``log info`` on a FIFO, > 75 s)."""


def main_within(argv: list[str], seconds: float = 10.0) -> int:
    """``main(argv)`` in-process, interrupted by SIGALRM after ``seconds`` (a blocked open()
    or read() returns to Python for the handler, which raises)."""
    import signal

    def expire(signum: int, frame: object) -> None:
        raise Hang(f"{' '.join(argv)}: no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        return main(argv)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


READERS: dict[str, tuple[list[str], str]] = {
    # command -> (argv with {} for the special file, what the error expects it to be)
    "log info": (["log", "info", "{}"], "a recording"),
    "log cat": (["log", "cat", "{}", "--channel", "/can/rx"], "a recording"),
    "log export": (["log", "export", "{}", "--format", "csv", "--out", "o.csv"], "a recording"),
    "replay": (["replay", "{}"], "a recording"),
    "calibrate fit": (["calibrate", "fit", "{}", "--config", STS, "-o", "m.yaml"], "recording"),
    "dbc check": (["dbc", "check", "--dbc", "{}"], "a DBC file"),
    "dbc decode": (["dbc", "decode", "{}"], "a candump text file"),
}
KIND_WORDS = {"fifo": "is a FIFO", "zero": "is a character device", "dir": "is a directory"}


@pytest.mark.parametrize("suffix", [".mcap", ".log"])
@pytest.mark.parametrize("kind", list(KIND_WORDS))
@pytest.mark.parametrize("command", list(READERS))
def test_special_files_as_inputs_are_named_not_waited_on(
    command: str,
    kind: str,
    suffix: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """On main ``log info``/``log cat`` on a FIFO hung, ``export``/``replay`` called it an
    "empty file", ``log info /dev/zero`` "empty file", ``dbc decode /dev/zero`` "file not
    found" and ``dbc check --dbc /dev/zero`` "is a directory"."""
    if command == "log cat" and suffix == ".log":
        pytest.skip("log cat reads MCAP recordings only (refused by its suffix)")
    monkeypatch.chdir(tmp_path)
    special = tmp_path / f"special{suffix}"
    if kind == "dir":
        special.mkdir()
    else:
        make_special(special, kind)
    argv, expected = READERS[command]
    rc = main_within([a.replace("{}", str(special)) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"special{suffix}: " in lines[0] and expected in lines[0], err
    if command != "calibrate fit":  # its own words: "not a regular file, expected a recording"
        assert KIND_WORDS[kind] in lines[0], err
    assert sorted(os.listdir(tmp_path)) == [special.name]


# ---- a full log file system at start (issue 25 item 2) --------------------------------------


def test_run_controls_when_the_log_cannot_be_created_simulated_enospc(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    """On main: exit 2 "cannot write logs to ...: No space left on device", no control."""
    import errno

    from semiactive.daemon.logwriter import RunLog

    def full(self: RunLog, part: int) -> Path:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(RunLog, "_reserve", full)
    import can
    import cantools

    db = cantools.database.load_file(str(ROOT / "dbc" / "semiactive.dbc"))
    status_id = db.get_message_by_name("CONTROLLER_STATUS").frame_id
    listener = can.Bus(interface="virtual", channel="enospc", receive_own_messages=False)
    argv = ["run", "--config", STS, "--bus", "virtual:enospc", "--log-dir", str(tmp_path)]
    try:
        rc = main_within([*argv, "--duration", "0.3"], 30)
        frames = []
        while (msg := listener.recv(timeout=0.0)) is not None:
            if msg.arbitration_id == status_id:
                frames.append(db.decode_message(status_id, msg.data))
    finally:
        listener.shutdown()
    _out, err = capsys.readouterr()
    assert rc == 0, err
    # the status frame says so on the bus: CS_LogDown set in every CONTROLLER_STATUS
    assert frames and all(f["CS_LogDown"] == 1 for f in frames)
    assert "Traceback" not in err
    assert "control starts without a log" in caplog.text  # the journal line
    assert " cycles (" in err and "FAILED" in err and "no log was written" in err
    assert int(err.split("semiactive run: ")[1].split()[0]) > 100  # it controlled


@pytest.fixture
def small_tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A 1 MiB tmpfs mounted in the test's directory (unmounted after), or a skip."""
    import shutil

    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, timeout=30)


def _fill(directory: Path, name: str) -> Path:
    """Write ``name`` until the file system is full."""
    path = directory / name
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        while os.write(fd, b"\0" * 4096):
            pass
    except OSError:
        pass  # ENOSPC: full
    finally:
        os.close(fd)
    return path


def test_run_controls_on_a_real_full_tmpfs(small_tmpfs: Path, tmp_path: Path) -> None:
    _fill(small_tmpfs, "filler")
    rc, _out, err = run_bounded(
        [
            "run",
            "--config",
            STS,
            "--bus",
            "virtual:fulltmpfs",
            "--log-dir",
            str(small_tmpfs),
            "--duration",
            "0.5",
        ],
        tmp_path,
        timeout=60,
    )
    assert rc == 0, err
    assert "Traceback" not in err and "control starts without a log" in err
    assert "No space left on device" in err and " cycles (" in err


def test_retention_makes_room_on_a_real_full_tmpfs_before_the_first_file(
    small_tmpfs: Path, tmp_path: Path
) -> None:
    """On main the first file was opened before retention ran: exit 2 with old logs that
    ``retention_min_free_bytes`` would have deleted."""
    old = _fill(small_tmpfs, "semiactive-20200101T000000Z-0001.mcap")
    os.utime(old, (1e9, 1e9))
    cfg = yaml.safe_load(STS_TEXT)
    cfg["logging"]["retention_min_free_bytes"] = 512 * 1024
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(cfg))
    rc, _out, err = run_bounded(
        [
            "run",
            "--config",
            str(path),
            "--bus",
            "virtual:retention",
            "--log-dir",
            str(small_tmpfs),
            "--duration",
            "0.5",
        ],
        tmp_path,
        timeout=60,
    )
    assert rc == 0, err
    assert f"log retention deleted {old}" in err
    assert "FAILED" not in err and not old.exists()
    assert [p.name for p in small_tmpfs.iterdir() if p.name.endswith("-0001.mcap")]


# ---- figures of a log that does not cover the run (issue 25 item 7) -------------------------


def test_hil_run_says_how_much_of_the_scenario_a_short_log_covers_and_exits_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """On main a log cut short by a full disk (15.2 of 20 s) gave its figures with exit 0."""
    from semiactive.hil import logread

    real = logread.read_run

    def cut_short(*args: object, **kw: object) -> logread.RunLogData:
        data = real(*args, **kw)  # type: ignore[arg-type]
        keep = len(data.cycles) * 6 // 10
        data.cycles, data.wheel_load = data.cycles[:keep], data.wheel_load[:keep]
        return data

    monkeypatch.setattr(logread, "read_run", cut_short)
    argv = ["hil", "run", "--scenario", "bump", "--controllers", "passive", "--lockstep"]
    rc = main_within([*argv, "--duration", "1", "--no-plots", "--out", str(tmp_path)], 60)
    out, err = capsys.readouterr()
    assert rc == 1, err
    assert "WARNING: the passive log covers only 0.6 of 1 s of the scenario" in out
    assert "does not cover the 1 s scenario (passive 0.6 s" in err and "Traceback" not in err


def test_a_log_that_covers_the_scenario_is_exit_0(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["hil", "run", "--scenario", "bump", "--controllers", "passive", "--lockstep"]
    rc = main_within([*argv, "--duration", "0.5", "--no-plots", "--json", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    import json

    assert json.loads(out)["runs"]["passive"]["log_covers_s"] == pytest.approx(0.5)


# ---- tracebacks (issue 25 item 6) ------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "edit", "words"),
    [
        (
            ["sim", "run"],
            ("seed: 1", "seed: -1"),
            "seed: Input should be greater than or equal to 0",
        ),
        (["hil", "run", "--controllers", "passive", "--out", "o"], ("seed: 1", "seed: -1"), "seed"),
        (["sim", "node", "--bus", "virtual"], ("seed: 1", "seed: -1"), "seed"),
        (["sim", "run"], ("height: 0.06", "height: 1e6"), "bump.height: Input should be less"),
    ],
    ids=["sim run seed -1", "hil run seed -1", "sim node seed -1", "bump height 1e6"],
)
def test_scenario_values_that_raised_tracebacks(
    argv: list[str],
    edit: tuple[str, str],
    words: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """On main: numpy's SeedSequence ValueError (seed -1) and an OverflowError in
    sensors.measure (a bump 1e6 m high), as tracebacks."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text(_bump(*edit))
    rc = main_within([*argv, "--scenario", "s.yaml"], 30)
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and words in err, err
    assert not (tmp_path / "o").exists()


def test_replay_of_a_log_whose_config_json_is_nested_5000_deep(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """On main: RecursionError traceback in ``replay``."""
    from semiactive.recording import McapRecorder, read_metadata

    meta = dict(read_metadata(LOG))
    meta["config_json"] = "[" * 5000 + "]" * 5000
    rec = McapRecorder(tmp_path / "deep.mcap", meta)
    rec.close()
    rc = main_within(["replay", str(tmp_path / "deep.mcap")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err, err
    assert "the recorded config is nested too deep" in err and len(err.strip().splitlines()) == 1


# ---- unbounded expansion (issue 25 item 5) --------------------------------------------------

HUGE_PERTURBATION = """
    perturbation:
      latency: {start: 0.0, stop: 0.999, step: 0.001}
      noise_scale: {start: 1, stop: 1000}
      sensor_rate_hz: {start: 1, stop: 1000}
      sprung_mass_scale: {start: 0.01, stop: 10.0, step: 0.01}
      map_scale: {start: 0.01, stop: 10.0, step: 0.01}
"""


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        (
            """    perturbation:
      latency: [0.0, 0.005]          # s between sampling and actuation
      noise_scale: [1, 10]           # x every sensor's noise rms
      sensor_rate_hz: [null, 200]    # IMU and travel rate; null = 1 kHz
""",
            HUGE_PERTURBATION,
            "jobs.1 (perturbed): 2.4e+16 runs (scenario 1 x vehicle 1 x damper 1 x seed 6 x "
            "controller 4 x latency 1000 x noise_scale 1000",
        ),
        (
            "    seeds: 6\n",
            "    seeds: {start: 1, stop: 1000000}\n"
            "    currents: {start: 0, stop: 4.2, step: 1e-5}\n",
            "jobs.0 (front-rough): 4.2e+11 runs (seeds 1000000 x runs per seed 420",
        ),
    ],
    ids=["simulate product 2e16", "front 4e11"],
)
def test_a_campaign_product_is_bounded_before_it_is_built(
    old: str,
    new: str,
    words: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """On main each axis passed the 1e6 limit and itertools.product took 2.7 GB in 24 s before
    a MemoryError (here bounded by a 10 s deadline)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "k.yaml").write_text(_campaign(old, new))
    rc = main_within(["sim", "campaign", "plan", "k.yaml"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err, err
    assert words in err and "more than 1000000" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (
            ["analyze", "pareto", "--kp", ",".join(str(10_000 + k) for k in range(5000))],
            "--kp: 5000 values, more than 1000",
        ),
        (
            ["analyze", "pareto", "--kp", ",".join(str(10_000 + k) for k in range(900))],
            "76500 optimisations (5 struts x 900 kp x (15 points + 2 optima)), more than 50000",
        ),
        (
            ["analyze", "sweep", "--kp", ",".join(str(10_000 + k) for k in range(5000))],
            "--kp: 5000 values, more than 1000",
        ),
    ],
    ids=["pareto 5000 kp", "pareto 76500 optimisations", "sweep 5000 kp"],
)
def test_analyze_bounds_its_cost_before_starting(
    argv: list[str], words: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """On main ``analyze pareto --kp`` with 5000 values started a 9-hour progress bar."""
    rc = main_within([*argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_analyze_pareto_says_its_cost_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main_within(
        ["analyze", "pareto", "--struts", "Y1", "--points", "2", "--out", str(tmp_path)]
    )
    err = capsys.readouterr().err
    assert rc == 0 and "analyze pareto: 4 optimisations (1 struts x 1 kp x (2 points" in err


# ---- physics no car has (issue 25 item 8) ---------------------------------------------------

_FL = "fl: {sprung_mass: 493,"
RANGE_CASES = [
    # (id, argv, file name, file text, words of the error)
    ("sprung mass 1e30", _sts(_FL, "fl: {sprung_mass: 1e30,"), "sprung_mass: 1e+30 kg is outside"),
    ("max_current 1e308", _sts("max_current: 4.2", "max_current: 1e308"), "max_current: 1e+308 A"),
    ("cog_height 1e300", _sts("cog_height: 0.55", "cog_height: 1e300"), "cog_height: 1e+300 m"),
    (
        "current_ramp_rate 1e9",
        _sts("current_ramp_rate: 100.0", "current_ramp_rate: 1e9"),
        "safety.current_ramp_rate: 1e+09 A/s is outside 0.01..100000 A/s",
    ),
    (
        "rms_window 1e-30",
        _sts("rms_window: 0.5 ", "rms_window: 1e-30 "),
        "controller.adaptive.rms_window: 1e-30 s is outside",
    ),
    (
        "queue_size 1e18",
        _sts("queue_size: 100000", "queue_size: 1000000000000000000"),
        "logging.queue_size: 1e+18 records is outside",
    ),
    (
        "logging.directory /dev/null-like",
        _sts("directory: /var/log/semiactive", "directory: zero"),
        "logging.directory zero: is a character device, expected a directory",
    ),
]


@pytest.mark.parametrize("command", [["run", "--check", "--config"], ["config", "check"]])
@pytest.mark.parametrize(("name", "text", "words"), RANGE_CASES, ids=[c[0] for c in RANGE_CASES])
def test_configs_no_car_has_are_refused_naming_the_range(
    command: list[str],
    name: str,
    text: str,
    words: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "c.yaml").write_text(text)
    if "zero" in name or "/dev/null" in name:
        make_special(tmp_path / "zero", "zero")
    rc = main_within([*command, "c.yaml"])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, err
    if "outside" in words:
        assert 'docs/daemon.md, "Physical ranges"' in err


CAMPAIGN_RANGE_CASES = [
    (
        "front currents 1e9 A",
        _campaign("    seeds: 6\n", "    seeds: 6\n    currents: [1.0, 1e9]\n"),
        "constant_current setting: 1e+09 A is outside 0..50 A",
    ),
    (
        "latency 1e9 s",
        _campaign("latency: [0.0, 0.005]", "latency: [0.0, 1e9]"),
        "perturbation.latency: 1e+09 s is outside 0..1 s",
    ),
    (
        "sensor rate 1e9 Hz",
        _campaign("sensor_rate_hz: [null, 200]", "sensor_rate_hz: [null, 1e9]"),
        "perturbation.sensor_rate_hz: 1e+09 Hz is outside",
    ),
    (
        "noise x1e300",
        _campaign("noise_scale: [1, 10]", "noise_scale: [1, 1e300]"),
        "perturbation.noise_scale: 1e+300 x is outside",
    ),
    (
        "seed -5",
        _campaign("seed: {start: 1, stop: 6}", "seed: {start: -5, stop: 6}"),
        "jobs.1.seed: -5 is outside 0..",
    ),
]


@pytest.mark.parametrize(
    ("name", "text", "words"), CAMPAIGN_RANGE_CASES, ids=[c[0] for c in CAMPAIGN_RANGE_CASES]
)
def test_campaigns_no_car_has_are_refused_before_any_run(
    name: str,
    text: str,
    words: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """On main these planned and ran (a seed of -5 failed every run and the campaign exited 0)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "k.yaml").write_text(text)
    rc = main_within(["sim", "campaign", "plan", "k.yaml"])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    ("flag", "value", "words"),
    [("--ms", "1e-30", "--ms: 1e-30 kg is outside 10..5000 kg"), ("--kt", "1e300", "--kt: 1e+300")],
)
def test_analyze_quarter_car_no_car_has(
    flag: str, value: str, words: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main_within(["analyze", "sweep", flag, value, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_the_physical_ranges_table_in_the_docs_is_the_code_s() -> None:
    from semiactive.config import PHYSICAL_RANGES

    doc = (ROOT / "docs" / "daemon.md").read_text()
    section = doc.split("## Physical ranges", 1)[1].split("\n## ", 1)[0]
    rows = {
        cells[0].strip("` "): cells[1:]
        for line in section.splitlines()
        if line.startswith("| `")
        for cells in [[c.strip() for c in line.strip("|").split("|")]]
    }
    assert set(rows) == set(PHYSICAL_RANGES)
    for key, r in PHYSICAL_RANGES.items():
        assert rows[key] == [f"{r.lo:g}", f"{r.hi:g}", r.unit, r.why], key


# ---- config check is run --check (issue 25 item 11) -----------------------------------------

CHECK_CASES = {
    "missing DBC": _sts("dbc: builtin:semiactive", "dbc: nope.dbc"),
    "missing damper map": _sts("damper_map: builtin:default", "damper_map: nope.yaml"),
    "unknown bus interface": _sts("interface: socketcan", "interface: kvasr"),
    "SecOC without a key": _sts("fd: false", "fd: true").replace(
        "authenticate: []", "authenticate: [IMU]\n  key_file: nope.key"
    ),
    "good": STS_TEXT,
}


@pytest.mark.parametrize("name", list(CHECK_CASES))
def test_config_check_is_run_check(
    name: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """On main ``config check`` validated the schema and the cross-field rules only: a config
    with a missing DBC, map or key, or an unknown bus interface passed it and failed
    ``run --check``."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "c.yaml").write_text(CHECK_CASES[name])
    results = []
    for argv in (["config", "check", "c.yaml"], ["run", "--check", "--config", "c.yaml"]):
        rc = main_within(argv)
        out, err = capsys.readouterr()
        results.append((rc, err.strip().splitlines()[-1:] if rc else out))
    assert results[0] == results[1]
    assert results[0][0] == (0 if name == "good" else 2)


# ---- metadata trusted (issue 25 item 10) ----------------------------------------------------


def _recording(path: Path, **meta: str) -> Path:
    from semiactive.recording import McapRecorder, read_metadata

    rec = McapRecorder(path, {**read_metadata(LOG), **meta})
    rec.close()
    return path


def test_a_bit_flip_in_the_metadata_record_is_damage_not_complete(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """On main ``log info`` said "complete" for 3 of 3 bit flips inside the metadata record
    (MCAP has no CRC over it; the writer now puts one into it)."""
    path = _recording(tmp_path / "r.mcap", vehicle="flip-me-vehicle")
    data = bytearray(path.read_bytes())
    at = data.index(b"flip-me-vehicle")
    data[at] ^= 0x01  # "f" -> "g": still UTF-8, the lengths intact
    path.write_bytes(bytes(data))
    assert main_within(["log", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "DAMAGED: the semiactive metadata record at byte" in out and "fails its CRC-32" in out
    assert "complete" not in out
    rc = main_within(["replay", str(path)])
    err = capsys.readouterr().err
    assert rc == 2 and "fails its CRC-32: its config and inputs are not trusted" in err, err


def test_an_intact_recording_still_reads_complete(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _recording(tmp_path / "r.mcap")
    assert main_within(["log", "info", str(path)]) == 0
    assert "complete" in capsys.readouterr().out


@pytest.mark.parametrize("version", ["99", "abc"])
def test_an_unknown_format_version_is_refused(
    version: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """On main ``replay`` accepted ``format_version`` 99 or ``abc``."""
    import semiactive.recording as recording

    monkeypatch.setattr(recording, "FORMAT_VERSION", version)
    path = _recording(tmp_path / "r.mcap")
    monkeypatch.undo()
    rc = main_within(["replay", str(path)])
    err = capsys.readouterr().err
    assert rc == 2 and f"format_version '{version}' is not one this semiactive reads" in err, err
    assert main_within(["log", "info", str(path)]) == 0
    assert "DAMAGED: format_version" in capsys.readouterr().out


# ---- the smaller ones (issue 25 item 12) -----------------------------------------------------


def test_replay_allow_truncated_replays_a_killed_drive(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """On main a SIGKILLed drive could not be replayed at all (no --allow-truncated)."""
    cut = tmp_path / "killed.mcap"
    blob = Path(LOG).read_bytes()
    cut.write_bytes(blob[: len(blob) * 6 // 10])
    assert main_within(["replay", str(cut)]) == 2
    assert "truncated MCAP" in capsys.readouterr().err
    rc = main_within(["replay", str(cut), "--allow-truncated"])
    out, err = capsys.readouterr()
    assert rc in (0, 1), err
    assert "note: the recording is cut short" in out and "Traceback" not in err


def test_a_bus_that_does_not_open_leaves_no_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """On main each failed start left a 3-record log (a log per restart of the unit)."""
    logs = tmp_path / "logs"
    argv = ["run", "--config", STS, "--bus", "kvaser:0", "--log-dir", str(logs)]
    rc = main_within([*argv, "--duration", "0.1"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot open CAN bus kvaser:0" in err, err
    assert not list(logs.glob("*.mcap"))


# ---- special files as every other input (config, scenario, map, campaign, plan) --------------

INPUTS: dict[str, list[str]] = {
    # command -> argv with {} for the special file
    "run --check --config": ["run", "--check", "--config", "{}"],
    "config check": ["config", "check", "{}"],
    "sim run --scenario": ["sim", "run", "--scenario", "{}.yaml"],
    "sim run --config": ["sim", "run", "--scenario", "bump", "--config", "{}"],
    "hil run --scenario": ["hil", "run", "--scenario", "{}.yaml", "--out", "o"],
    "calibrate plot": ["calibrate", "plot", "{}", "--out", "o"],
    "calibrate diff": ["calibrate", "diff", "{}", "builtin:default"],
    "calibrate plan --config": ["calibrate", "plan", "--config", "{}", "-o", "p.yaml"],
    "sim campaign plan": ["sim", "campaign", "plan", "{}"],
    "analyze fallback --config": ["analyze", "fallback", "--config", "{}"],
}


@pytest.mark.parametrize("kind", list(KIND_WORDS))
@pytest.mark.parametrize("command", list(INPUTS))
def test_special_files_as_any_input_are_one_line_not_a_hang(
    command: str,
    kind: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = INPUTS[command]
    name = next(a for a in argv if "{}" in a).replace("{}", "special")
    special = tmp_path / name
    if kind == "dir":
        special.mkdir()
    else:
        make_special(special, kind)
    rc = main_within([a.replace("{}", "special") for a in argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert KIND_WORDS[kind] in lines[0] and name in lines[0], err
    assert sorted(os.listdir(tmp_path)) == [name]


@pytest.mark.parametrize(
    "argv",
    [
        ["calibrate", "plan", "-o", "{}/plan.yaml"],
        ["calibrate", "diff", "builtin:default", "builtin:default", "--out", "{}/plots"],
        ["log", "export", LOG, "--format", "csv", "--out", "{}/drive.csv"],
    ],
    ids=["calibrate plan -o", "calibrate diff --out", "log export --out"],
)
def test_outputs_on_a_full_file_system_are_one_line_and_leave_nothing(
    argv: list[str], small_tmpfs: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fill(small_tmpfs, "filler")
    rc = main_within([a.replace("{}", str(small_tmpfs)) for a in argv], 60)
    err = capsys.readouterr().err
    assert rc == 2 and "No space left on device" in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    left = sorted(p.name for p in small_tmpfs.rglob("*") if p.is_file())
    assert left == ["filler"], left
