"""No command writes over a file it reads (issue 14 item 7: ``calibrate fit in.mcap -o in.mcap
--force`` replaced the recording with YAML).

Every command's outputs (the options in :data:`semiactive.cli.OUTPUT_DESTS`) are checked against
every file named on its command line before any work, by device and inode (the same file also
through a symlink or a hard link): one line, exit 2, the input byte for byte as it was.
"""

from __future__ import annotations

import argparse
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from test_calibration_simlog import SMALL_PLAN, run_cli, write_sim_log

from semiactive.atomic import OutputIsInputError, protect_inputs, write_text_atomic
from semiactive.cli import OUTPUT_DESTS, build_parser
from semiactive.config import builtin_config_path

CONFIG = builtin_config_path()

Alias = Callable[[Path, Path], Path]


def _same(inp: Path, tmp: Path) -> Path:
    return inp


def _symlink(inp: Path, tmp: Path) -> Path:
    link = tmp / "link-to-input"
    link.symlink_to(inp)
    return link


def _hardlink(inp: Path, tmp: Path) -> Path:
    link = tmp / "hardlink-of-input"
    os.link(inp, link)
    return link


def _relative_other_spelling(inp: Path, tmp: Path) -> Path:
    sub = tmp / "sub"
    sub.mkdir(exist_ok=True)
    return sub / ".." / inp.name


ALIASES = {
    "same path": _same,
    "symlink": _symlink,
    "hard link": _hardlink,
    "other spelling": _relative_other_spelling,
}


@pytest.fixture(params=list(ALIASES), ids=list(ALIASES))
def alias(request: pytest.FixtureRequest) -> Alias:
    return ALIASES[request.param]


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    """A real calibration recording: on main ``fit --force`` replaced it with the map."""
    path, _ = write_sim_log(tmp_path / "in.mcap", SMALL_PLAN)
    return path


def _refused(args: list[str], inp: Path, output: Path) -> None:
    before = inp.read_bytes()
    rc, out, err = run_cli(args)
    assert rc == 2, (rc, out, err)
    line = err.strip()
    assert "\n" not in line and line.startswith("semiactive: error: "), err
    assert f"{output}: is the input " in line and "refusing to overwrite an input" in line
    assert inp.read_bytes() == before  # untouched, byte for byte
    assert not [p for p in inp.parent.iterdir() if p.name.endswith(".tmp")]


def test_calibrate_fit_refuses_to_write_over_its_recording(
    recording: Path, tmp_path: Path, alias: Alias
) -> None:
    out = alias(recording, tmp_path)
    args = ["calibrate", "fit", str(recording), "--config", str(CONFIG), "-o", str(out)]
    _refused([*args, "--force"], recording, out)


def test_calibrate_fit_checks_every_log_and_the_config(recording: Path, tmp_path: Path) -> None:
    second = tmp_path / "second.mcap"
    shutil.copy(recording, second)
    config = tmp_path / "vehicle.yaml"
    shutil.copy(CONFIG, config)
    for victim in (second, config):
        args = ["calibrate", "fit", str(recording), str(second), "--config", str(config)]
        _refused([*args, "-o", str(victim), "--force"], victim, victim)


def test_calibrate_plan_refuses_to_replace_its_base_config(tmp_path: Path, alias: Alias) -> None:
    base = tmp_path / "vehicle.yaml"
    shutil.copy(CONFIG, base)
    out = alias(base, tmp_path)
    _refused(["calibrate", "plan", "--config", str(base), "-o", str(out)], base, out)


def test_directory_outputs_that_are_an_input_file_are_refused(tmp_path: Path) -> None:
    cal = tmp_path / "damper.yaml"
    cal.write_text("a calibration file\n")  # refused before it is read
    scenario = tmp_path / "bump.yaml"
    scenario.write_text("name: bump\n")
    cases: list[tuple[list[str], Path]] = [
        (["calibrate", "plot", str(cal), "--out", str(cal)], cal),
        (["calibrate", "diff", str(cal), "builtin:default", "--out", str(cal)], cal),
        (["sim", "compare", "--scenario", str(scenario), "--out", str(scenario)], scenario),
        (["hil", "run", "--scenario", str(scenario), "--out", str(scenario)], scenario),
        (["run", "--config", str(CONFIG), "--log-dir", str(CONFIG)], CONFIG),
        (["analyze", "fallback", "--config", str(CONFIG), "--out", str(CONFIG)], CONFIG),
        (["sim", "campaign", "run", str(scenario), "--out", str(scenario)], scenario),
        (["sim", "front", "--scenario", str(scenario), "--out", str(scenario)], scenario),
    ]
    for args, victim in cases:
        try:
            build_parser().parse_args(args)
        except SystemExit:
            continue  # this command has no such option (checked by the walk below)
        _refused(args, victim, victim)


def test_files_written_into_an_output_directory_never_replace_an_input(tmp_path: Path) -> None:
    inp = tmp_path / "fig5_5.png"
    inp.write_bytes(b"an input that happens to have an output's name")
    with protect_inputs([str(inp), "builtin:default", None, ["x"]]):
        with pytest.raises(OutputIsInputError, match="refusing to overwrite an input"):
            write_text_atomic(tmp_path / "fig5_5.png", "plot")
        write_text_atomic(tmp_path / "other.png", "plot")  # anything else is fine
    assert inp.read_bytes() == b"an input that happens to have an output's name"
    write_text_atomic(inp, "now it may")  # protection ends with the command
    assert inp.read_text() == "now it may"


def test_a_new_output_and_a_different_existing_one_are_fine(tmp_path: Path) -> None:
    base = tmp_path / "vehicle.yaml"
    shutil.copy(CONFIG, base)
    old = tmp_path / "plan.yaml"
    old.write_text("old plan\n")
    for out in (tmp_path / "new.yaml", old):
        rc, _, err = run_cli(["calibrate", "plan", "--config", str(base), "-o", str(out)])
        assert rc == 0, err
        assert "schedule:" in out.read_text()
    assert base.read_bytes() == CONFIG.read_bytes()


# ---- every command names its outputs so that the check sees them ---------------------------


def _leaf_parsers(parser: argparse.ArgumentParser, path: str = "") -> Iterator[tuple[str, Any]]:
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
    for action in subs:
        for name, child in action.choices.items():
            yield from _leaf_parsers(child, f"{path} {name}".strip())


WRITES = ("write", "output", "directory for", " go ", "results directory", "log directory")


def test_every_option_that_names_an_output_is_known_to_the_check() -> None:
    seen_outputs = set()
    for command, parser in _leaf_parsers(build_parser()):
        for action in parser._actions:
            if not action.option_strings or action.nargs == 0:
                continue  # positionals are inputs; flags name no file
            text = f"{action.help or ''} {action.metavar or ''}".lower()
            names_a_file = action.metavar in ("DIR", "FILE", "PLOTDIR") or "dir" in text
            if names_a_file and any(w in f" {text} " for w in WRITES):
                assert action.dest in OUTPUT_DESTS, (command, action.option_strings, text)
            if action.dest in OUTPUT_DESTS:
                seen_outputs.add(action.dest)
    assert seen_outputs == OUTPUT_DESTS  # no stale names in the set either
