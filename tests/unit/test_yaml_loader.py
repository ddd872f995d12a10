"""The one YAML loader of every file the tool reads (semiactive.config.load_yaml/parse_yaml):
size, depth, alias expansion and duplicate keys refused with one line naming the file, on
libyaml's parser and on PyYAML's pure-Python one alike (issue 14 item 5)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from semiactive.config import (
    YAML_MAX_BYTES,
    YAML_MAX_DEPTH,
    ConfigError,
    load_yaml,
    parse_yaml,
)

PARSERS = [False, True]
PARSER_IDS = ["libyaml", "pure-python"]


def _refusal(text: str, pure_python: bool) -> str:
    with pytest.raises(ConfigError) as info:
        parse_yaml(text, "f.yaml", ConfigError, pure_python=pure_python)
    message = str(info.value)
    assert len(message.splitlines()) == 1, message
    assert message.startswith("f.yaml: ")
    return message


@pytest.mark.parametrize("pure_python", PARSERS, ids=PARSER_IDS)
def test_duplicate_key_refused(pure_python: bool) -> None:
    text = "controller:\n  rate_hz: 1000\n  kind: adaptive\n  rate_hz: 10\n"
    message = _refusal(text, pure_python)
    assert "line 4" in message and "duplicate key 'rate_hz' (first at line 2)" in message


@pytest.mark.parametrize("pure_python", PARSERS, ids=PARSER_IDS)
def test_duplicate_key_in_flow_mapping_refused(pure_python: bool) -> None:
    assert "duplicate key 'x'" in _refusal("a: {x: 1, x: 2}\n", pure_python)


@pytest.mark.parametrize("pure_python", PARSERS, ids=PARSER_IDS)
def test_merge_key_override_is_not_a_duplicate(pure_python: bool) -> None:
    data = parse_yaml("base: &b {a: 1, c: 3}\nx:\n  <<: *b\n  a: 2\n", "f", pure_python=pure_python)
    assert data["x"] == {"a": 2, "c": 3}


@pytest.mark.parametrize("depth", [YAML_MAX_DEPTH + 1, 1000, 100_000])
@pytest.mark.parametrize("pure_python", PARSERS, ids=PARSER_IDS)
def test_deep_nesting_refused(pure_python: bool, depth: int) -> None:
    text = "vehicle: " + "[" * depth + "]" * depth
    message = _refusal(text, pure_python)
    assert "nest" in message  # "nested deeper than 32 levels" / libyaml's "nesting depth"


@pytest.mark.parametrize("pure_python", PARSERS, ids=PARSER_IDS)
def test_nesting_at_the_limit_accepted(pure_python: bool) -> None:
    depth = YAML_MAX_DEPTH - 1  # plus the top-level mapping
    data = parse_yaml("v: " + "[" * depth + "]" * depth, "f", pure_python=pure_python)
    assert isinstance(data["v"], list)


@pytest.mark.parametrize("pure_python", PARSERS, ids=PARSER_IDS)
def test_alias_bomb_refused_quickly(pure_python: bool) -> None:
    text = "a0: &a0 [" + ",".join(["1"] * 10) + "]\n"
    text += "".join(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 10) + "]\n" for i in range(1, 9))
    assert "aliases expanded" in _refusal(text, pure_python)


@pytest.mark.parametrize("pure_python", PARSERS, ids=PARSER_IDS)
def test_exponent_without_dot_is_a_number(pure_python: bool) -> None:
    """YAML 1.1 reads ``1e-300`` as text, which pydantic's lax mode then parsed as a number
    behind the schema's back; the loader reads it as the float it is (YAML 1.2)."""
    text = "a: 1e-300\nb: 1E12\nc: -2e+3\nd: 1.5e3\ne: 1e\nf: +e3\ng: .5e1\nh: 12\n"
    data = parse_yaml(text, "f", pure_python=pure_python)
    assert data == {
        "a": 1e-300,
        "b": 1e12,
        "c": -2000.0,
        "d": 1500.0,
        "e": "1e",
        "f": "+e3",
        "g": 5.0,
        "h": 12,
    }
    assert isinstance(data["h"], int)


def test_file_over_the_size_limit_refused_without_parsing(tmp_path: Path) -> None:
    f = tmp_path / "big.yaml"
    with f.open("w") as out:
        out.write("vehicle:\n  name: x\n")
        line = "# " + "x" * 1000 + "\n"
        while out.tell() <= YAML_MAX_BYTES:
            out.write(line)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=rf"^{f}: \d+ bytes, larger than the 1 MiB limit"):
        load_yaml(f)
    assert time.perf_counter() - t0 < 5.0  # nothing parsed (the 60 MB file took > 25 s)


def test_an_endless_device_is_refused_unread() -> None:
    with pytest.raises(ConfigError, match="/dev/zero: is a character device, expected a YAML"):
        load_yaml("/dev/zero")


def test_not_utf8_refused(tmp_path: Path) -> None:
    f = tmp_path / "bin.yaml"
    f.write_bytes(b"a: 1\n\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match=rf"^{f}: not UTF-8 text \(byte 5"):
        load_yaml(f)


def test_directory_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="is a directory, expected a YAML file"):
        load_yaml(tmp_path)
    with pytest.raises(ConfigError, match=r"nope\.yaml: file not found"):
        load_yaml(tmp_path / "nope.yaml")


def test_every_yaml_reader_uses_the_shared_loader(tmp_path: Path) -> None:
    """Config, scenario, damper map and campaign files all refuse a duplicate key."""
    from semiactive.campaign.spec_file import load_campaign
    from semiactive.damper_file import DamperMapError, load_damper_map
    from semiactive.hil_sim.scenario import ScenarioError, load_scenario

    f = tmp_path / "dup.yaml"
    f.write_text("a: 1\na: 2\n")
    for load, error in (
        (load_yaml, ConfigError),
        (load_scenario, ScenarioError),
        (load_damper_map, DamperMapError),
        (load_campaign, ConfigError),
    ):
        with pytest.raises(error, match="duplicate key 'a'"):
            load(f)
