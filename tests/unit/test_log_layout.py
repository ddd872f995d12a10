"""``semiactive log layout``: the Foxglove layout in the package, and what it plots."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from semiactive.cli import main
from semiactive.logtools.layout import build_layout, packaged_layout_path
from semiactive.recording.schemas import MESSAGES


def _paths(node: object) -> list[str]:
    if isinstance(node, dict):
        found = [str(node["value"])] if "value" in node and isinstance(node["value"], str) else []
        if "topicPath" in node:
            found.append(str(node["topicPath"]))
        return found + [p for v in node.values() for p in _paths(v)]
    if isinstance(node, list):
        return [p for v in node for p in _paths(v)]
    return []


def test_the_packaged_layout_is_the_builders_output() -> None:
    # regenerate: python -c "from semiactive.logtools.layout import *;
    #   packaged_layout_path().write_text(build_layout())"
    assert packaged_layout_path().read_text() == build_layout()


def test_every_plotted_field_exists() -> None:
    """Each path names a channel of the log and a field of its message (decoded channels:
    a DBC signal), so no plot of the layout stays empty for a typo."""
    from semiactive.daemon.decoded import DecodedSignals
    from semiactive.firmware_interface.codec import load_database

    doc = json.loads(packaged_layout_path().read_text())
    paths = _paths(doc)
    assert len(paths) > 20
    decoded = DecodedSignals(load_database(), ["AMPLIFIER_STATUS", "WHEEL_LOAD"])
    for path in paths:
        topic, _, field = path.partition(".")
        if topic in decoded.channels:
            assert field in decoded.channels[topic].signals, path
            continue
        cls = MESSAGES[topic]
        desc = cls.DESCRIPTOR
        for part in field.split(".") if field else []:
            name = part.split("[")[0]
            f = desc.fields_by_name[name]  # KeyError: a path to no field
            desc = f.message_type or desc
    kinds = {p.split(".")[0] for p in paths}
    assert {"/control/cycle", "/status", "/events", "/can/decoded/AMPLIFIER_STATUS"} <= kinds


def test_cli_writes_the_layout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "semiactive.json"
    assert main(["log", "layout", "-o", str(out)]) == 0
    assert out.read_text() == packaged_layout_path().read_text()
    assert main(["log", "layout", "-o", str(out)]) == 2
    assert "exists (--force" in capsys.readouterr().err
    assert main(["log", "layout", "-o", str(tmp_path / "no" / "x.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["log", "layout", "-o", str(out), "--force"]) == 0
    assert main(["log", "layout"]) == 0
    assert json.loads(capsys.readouterr().out)["content"]["type"] == "tabs"
