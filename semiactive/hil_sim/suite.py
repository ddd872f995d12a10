"""The road suite (docs/suite.md): a tune set and a check set of ordinary scenario files.

Layout (``scenarios/suite/``)::

    suite.yaml            sets: {tune: {seeds: [...]}, check: {seeds: [...]}}
    tune/*.yaml           one scenario per road, each with a ``suite:`` block
    check/*.yaml
    roads/                the road files the ``profile`` segments read

Each scenario's ``suite:`` block (``family``, ``vehicles``, ``case: {kind, speed, size}``) says
what it is, so nothing is guessed from file names. :func:`load_suite` validates the lot;
:func:`suite_cases` gives the (kind, speed, size, seed) cases whose disjointness between the
sets is the split rule.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError, field_validator

from semiactive.config import ConfigError, _format_errors, load_yaml
from semiactive.hil_sim.scenario import (
    SCENARIO_DIR,
    SUITE_FAMILIES,
    ScenarioError,
    _Strict,
    load_scenario,
)

FAMILIES = SUITE_FAMILIES
SETS = ("tune", "check")
SUITE_DIR = SCENARIO_DIR / "suite"
"""The repository's suite (``scenarios/suite``)."""


@dataclass(frozen=True)
class SuiteRoad:
    """One road of a set: a scenario file and what it stands for."""

    name: str  # "<set>/<file stem>", unique
    path: Path  # absolute path of the scenario YAML
    family: str
    vehicles: tuple[str, ...]  # ("quarter", "full") or ("full",)
    set: str
    case: tuple[str, float, str | None]  # (kind, speed [m/s], size label or None)


@dataclass(frozen=True)
class SuiteSet:
    name: str
    roads: tuple[SuiteRoad, ...]
    seeds: tuple[int, ...]


class _SetSpec(_Strict):
    seeds: list[int] = Field(min_length=1, description="road and sensor noise seeds")

    @field_validator("seeds")
    @classmethod
    def _unique(cls, seeds: list[int]) -> list[int]:
        if len(set(seeds)) != len(seeds):
            raise ValueError("seeds must be unique")
        return seeds


class _SuiteFile(_Strict):
    sets: dict[str, _SetSpec]

    @field_validator("sets")
    @classmethod
    def _known(cls, sets: dict[str, _SetSpec]) -> dict[str, _SetSpec]:
        unknown = sorted(set(sets) - set(SETS))
        if unknown:
            raise ValueError(f"unknown set {unknown[0]!r}: expected {' or '.join(SETS)}")
        return sets


def _read_suite_file(path: Path) -> _SuiteFile:
    try:
        data: Any = load_yaml(path)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: (top level): expected a mapping")
    try:
        return _SuiteFile.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_errors(str(path), err)) from None


def load_suite(set_name: str, root: Path | None = None) -> SuiteSet:
    """The roads and seeds of set ``set_name`` (``tune`` or ``check``) of the suite at
    ``root`` (default: the repository's ``scenarios/suite``)."""
    if set_name not in SETS:
        raise ScenarioError(f"unknown suite set {set_name!r}: expected {' or '.join(SETS)}")
    root = (root if root is not None else SUITE_DIR).resolve()
    suite_file = root / "suite.yaml"
    if not suite_file.is_file():
        raise ScenarioError(f"{suite_file}: suite file not found (is {root} a road suite?)")
    spec = _read_suite_file(suite_file)
    if set_name not in spec.sets:
        raise ScenarioError(f"{suite_file}: sets.{set_name}: required key missing")
    folder = root / set_name
    files = sorted(folder.glob("*.yaml")) if folder.is_dir() else []
    if not files:
        raise ScenarioError(f"{folder}: no scenario files (*.yaml) for set {set_name!r}")
    roads: list[SuiteRoad] = []
    for path in files:
        scenario = load_scenario(path)
        info = scenario.suite
        if info is None:
            raise ScenarioError(f"{path}: suite: required key missing (family, vehicles, case)")
        if scenario.vehicle not in info.vehicles:
            raise ScenarioError(
                f"{path}: vehicle {scenario.vehicle!r} is not one of suite.vehicles {info.vehicles}"
            )
        if abs(info.case.speed - scenario.speed) > 1e-9:
            raise ScenarioError(
                f"{path}: suite.case.speed {info.case.speed:g} m/s is not the scenario's "
                f"speed ({scenario.speed:g} m/s)"
            )
        roads.append(
            SuiteRoad(
                name=f"{set_name}/{path.stem}",
                path=path,
                family=info.family,
                vehicles=tuple(info.vehicles),
                set=set_name,
                case=(info.case.kind, float(info.case.speed), info.case.size),
            )
        )
    return SuiteSet(set_name, tuple(roads), tuple(spec.sets[set_name].seeds))


def suite_cases(s: SuiteSet) -> set[tuple[str, float, str | None, int]]:
    """(kind, speed [m/s], size, seed) of every road x seed of the set."""
    return {(*road.case, seed) for road in s.roads for seed in s.seeds}
