"""Campaign files: YAML in, validated axes out, expanded (lazily) into RunSpecs.

A campaign is a list of jobs. A ``simulate`` job is the cartesian product of its axes; a
``front`` job is the passive front of issue 11 (:func:`semiactive.hil_sim.front.front_specs`).
Every axis is a single value, a list, or a range ``{start, stop, step}`` (``stop`` included when
it falls on the grid: ``{start: 0, stop: 4.2, step: 0.1}`` is 43 values, computed as
``start + k * step`` and rounded to 12 significant digits, never accumulated). Errors name the
file and the key path (``c.yaml: jobs.0.seed.step: Input should be greater than 0``), like
:mod:`semiactive.config`, and are raised as :class:`~semiactive.config.ConfigError` (exit 2).

Example::

    name: robustness
    jobs:
      - name: grid
        kind: simulate
        scenario: [rough, bump]        # names in scenarios/, or paths (relative to this file)
        vehicle: quarter
        damper: [default, thesis]      # default: the config's map; or a damper variant
        controller:
          - adaptive                                        # a preset without a setting
          - {preset: constant_current, setting: {start: 0.5, stop: 2.0, step: 0.5}}  # [A]
          - {preset: linear, setting: [1500, 2500]}         # [N s/m]
        seed: {start: 1, stop: 6}
        perturbation:
          latency: [0.0, 0.005]        # s
          noise_scale: [1, 10]
          sensor_rate_hz: [null, 200]  # null = the DBC rate
      - name: front
        kind: front
        scenario: rough
        vehicle: quarter
        damper: default
        seeds: 6                       # seeds 1..6 (or a list / range)
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from semiactive.config import ConfigError, FieldProblem, load_yaml

MAX_RUNS = 1_000_000
"""A campaign larger than this is almost certainly a typo in a range."""

VehicleKind = Literal["quarter", "full"]


def _reject_bools(value: Any, where: str = "") -> None:
    # YAML's true/false inside a numeric axis would run as 1/0 (seeds, currents, scales)
    if isinstance(value, bool):
        raise ValueError(f"{where}must be a number, not {str(value).lower()}")
    if isinstance(value, list):
        for k, v in enumerate(value):
            _reject_bools(v, f"item {k}: ")
    elif isinstance(value, dict):
        for k, v in value.items():
            if k != "preset":
                _reject_bools(v, f"{k}: ")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_bool_numbers(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for name in _NUMERIC_AXES & set(data):
                try:
                    _reject_bools(data[name])
                except ValueError as exc:
                    raise FieldProblem(name, str(exc)) from None
        return data


_NUMERIC_AXES = frozenset(
    {"seed", "seeds", "setting", "currents", "dampings", "start", "stop", "step"}
    | {"latency", "noise_scale", "sensor_rate_hz", "sprung_mass_scale", "map_scale"}
)


def _round(x: float) -> float:
    # 12 significant digits: 0.1 * 3 is 0.3 (the key of a run must not depend on float noise)
    return float(f"{x:.12g}")


class FloatRange(_Strict):
    """``start``, ``start + step``, ... up to ``stop`` (included when on the grid)."""

    start: float
    stop: float
    step: float = Field(1.0, gt=0)

    @model_validator(mode="after")
    def _ordered(self) -> FloatRange:
        if not all(math.isfinite(v) for v in (self.start, self.stop, self.step)):
            raise ValueError("start, stop and step must be finite numbers")
        if self.stop < self.start:
            raise ValueError(f"stop ({self.stop:g}) is below start ({self.start:g})")
        if (self.stop - self.start) / self.step > MAX_RUNS:
            raise ValueError(f"more than {MAX_RUNS} values: is the step right?")
        return self

    def values(self) -> list[float]:
        n = math.floor((self.stop - self.start) / self.step + 1e-9) + 1
        return [_round(self.start + k * self.step) for k in range(n)]


class IntRange(_Strict):
    """``start`` .. ``stop`` (included) by ``step``: seeds."""

    start: int
    stop: int
    step: int = Field(1, gt=0)

    @model_validator(mode="after")
    def _ordered(self) -> IntRange:
        if self.stop < self.start:
            raise ValueError(f"stop ({self.stop}) is below start ({self.start})")
        if (self.stop - self.start) // self.step > MAX_RUNS:
            raise ValueError(f"more than {MAX_RUNS} values: is the step right?")
        return self

    def values(self) -> list[int]:
        return list(range(self.start, self.stop + 1, self.step))


def _shape(value: Any) -> str:
    # which member of an axis union to validate against, so an error names one reading of the
    # value (a range's bad step), not three (not an int, not a list, bad step)
    if isinstance(value, dict):
        return "<range>"
    if isinstance(value, list):
        return "<list>"
    return "<value>"


FloatAxis = Annotated[
    Annotated[FloatRange, Tag("<range>")]
    | Annotated[list[float], Tag("<list>")]
    | Annotated[float, Tag("<value>")],
    Discriminator(_shape),
]
OptionalFloatAxis = Annotated[
    Annotated[FloatRange, Tag("<range>")]
    | Annotated[list[float | None], Tag("<list>")]
    | Annotated[float | None, Tag("<value>")],
    Discriminator(_shape),
]
IntAxis = Annotated[
    Annotated[IntRange, Tag("<range>")]
    | Annotated[list[int], Tag("<list>")]
    | Annotated[int, Tag("<value>")],
    Discriminator(_shape),
]
StrAxis = Annotated[
    Annotated[list[str], Tag("<list>")] | Annotated[str, Tag("<value>")],
    Discriminator(_shape),
]


def axis_values(axis: Any) -> list[Any]:
    """The values of one axis: a range expanded, a scalar as a list of one."""
    if isinstance(axis, FloatRange | IntRange):
        return list(axis.values())
    if isinstance(axis, list):
        return list(axis)
    return [axis]


class ControllerAxis(_Strict):
    """One controller preset and the values of its parameter (current [A], damping [N s/m])."""

    preset: str = Field(min_length=1)
    setting: OptionalFloatAxis = None


ControllerItem = Annotated[
    Annotated[ControllerAxis, Tag("<range>")] | Annotated[str, Tag("<value>")],
    Discriminator(_shape),
]


class PerturbationAxes(_Strict):
    """Axes over the fields of :class:`semiactive.hil_sim.evaluate.Perturbation`."""

    latency: FloatAxis = 0.0
    """sampling to actuation [s]"""
    noise_scale: FloatAxis = 1.0
    """x every sensor's noise rms"""
    sensor_rate_hz: OptionalFloatAxis = None
    """IMU and travel rate [Hz]; null = the DBC rate"""
    sprung_mass_scale: FloatAxis = 1.0
    map_scale: FloatAxis = 1.0

    @field_validator("*", mode="after")
    @classmethod
    def _in_range(cls, axis: Any, info: ValidationInfo) -> Any:
        # latency and noise may be 0; a rate or a scale of 0 is not a perturbation but nonsense
        strict = info.field_name in ("sensor_rate_hz", "sprung_mass_scale", "map_scale")
        for v in axis_values(axis):
            if v is None:
                continue
            if not math.isfinite(v) or v < 0 or (strict and v == 0):
                raise ValueError(f"must be {'>' if strict else '>='} 0 (got {v})")
            if info.field_name in ("latency", "noise_scale", "sensor_rate_hz"):
                from semiactive.config import range_problem

                problem = range_problem(f"perturbation.{info.field_name}", v)
                if problem is not None:
                    raise ValueError(problem)
            scale = info.field_name in ("sprung_mass_scale", "map_scale")
            from semiactive.hil_sim.evaluate import MAX_SCALE

            if scale and not 1.0 / MAX_SCALE <= v <= MAX_SCALE:
                raise ValueError(f"must be within {1.0 / MAX_SCALE:g}..{MAX_SCALE:g} (got {v:g})")
        return axis


class SimulateJob(_Strict):
    """The cartesian product scenario x vehicle x damper x controller x seed x perturbation."""

    kind: Literal["simulate"]
    name: str = Field(min_length=1)
    scenario: StrAxis
    vehicle: Annotated[
        Annotated[list[VehicleKind], Tag("<list>")] | Annotated[VehicleKind, Tag("<value>")],
        Discriminator(_shape),
    ] = "quarter"
    damper: StrAxis = "default"
    controller: Annotated[
        Annotated[list[ControllerItem], Tag("<list>")]
        | Annotated[ControllerAxis, Tag("<range>")]
        | Annotated[str, Tag("<value>")],
        Discriminator(_shape),
    ]
    seed: IntAxis = 1
    perturbation: PerturbationAxes = Field(default_factory=PerturbationAxes)
    config: str | None = Field(None, description="vehicle config (default: the shipped one)")
    corner: Literal["all", "fl", "fr", "rl", "rr"] = Field(
        "all", description="corner reported; all = pooled over a full car's corners"
    )

    @model_validator(mode="after")
    def _non_empty(self) -> SimulateJob:
        for name in ("scenario", "vehicle", "damper", "controller", "seed"):
            if not axis_values(getattr(self, name)):
                raise ValueError(f"{name}: empty list (the job would have no runs)")
        from semiactive.config import range_problem

        seeds = self.seed
        lowest = seeds.start if isinstance(seeds, IntRange) else min(axis_values(seeds))
        problem = range_problem("run seed", lowest)
        if problem is not None:  # issue 25 item 8: every run failed and the campaign exited 0
            raise FieldProblem("seed", problem)
        return self

    def controllers(self) -> list[tuple[str, float | None]]:
        out: list[tuple[str, float | None]] = []
        for c in axis_values(self.controller):
            ctl = ControllerAxis(preset=c) if isinstance(c, str) else c
            out.extend((ctl.preset, s) for s in axis_values(ctl.setting))
        return out

    def perturbations(self) -> list[dict[str, Any]]:
        names = list(PerturbationAxes.model_fields)
        axes = [axis_values(getattr(self.perturbation, n)) for n in names]
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes)]

    def axis_sizes(self) -> dict[str, int]:
        """How many values each axis has (a perturbation axis by its field name), counted
        without building the product (issue 25 item 5: five axes of 1e6 passed one by one and
        the 1e18-run product took 2.7 GB before a MemoryError)."""
        sizes = {
            name: len(axis_values(getattr(self, name)))
            for name in ("scenario", "vehicle", "damper", "seed")
        }
        sizes["controller"] = len(self.controllers())
        for name in PerturbationAxes.model_fields:
            sizes[name] = len(axis_values(getattr(self.perturbation, name)))
        return sizes

    def count(self) -> int:
        return math.prod(self.axis_sizes().values())


class FrontJob(_Strict):
    """The passive front of one scenario, vehicle and damper (what ``sim front`` runs): every
    constant current and linear damping, and the controllers, on the same seeds."""

    kind: Literal["front"]
    name: str = Field(min_length=1)
    scenario: str
    vehicle: VehicleKind = "quarter"
    damper: str = "default"
    seeds: IntAxis = Field(
        6, description="a number N (seeds 1..N) or a list / range of road/noise seeds"
    )
    controllers: list[str] | None = Field(
        None, description="controller presets (default: the front's DEFAULT_CONTROLLERS)"
    )
    currents: FloatAxis | None = Field(None, description="constant currents [A] (default 0-4.2)")
    dampings: FloatAxis | None = Field(
        None, description="linear-damper emulations [N s/m] (default 500-8000)"
    )
    perturbation: dict[str, Any] = Field(
        default_factory=dict, description="one Perturbation (fields as in simulate jobs)"
    )
    config: str | None = None

    @model_validator(mode="after")
    def _seeds(self) -> FrontJob:
        if isinstance(self.seeds, int) and self.seeds < 1:
            raise ValueError("seeds: a number of seeds must be >= 1")
        if isinstance(self.seeds, int) and self.seeds > MAX_RUNS:
            raise ValueError(f"seeds: more than {MAX_RUNS} seeds")
        return self

    def seed_values(self) -> list[int]:
        if isinstance(self.seeds, int):
            return list(range(1, self.seeds + 1))
        return [int(v) for v in axis_values(self.seeds)]

    def axis_sizes(self) -> dict[str, int]:
        """Seeds and the runs per seed (passive settings and controllers), without building
        the runs."""
        from semiactive.hil_sim import front

        n_seeds = self.seeds if isinstance(self.seeds, int) else len(axis_values(self.seeds))
        currents = front.DEFAULT_CURRENTS if self.currents is None else axis_values(self.currents)
        dampings = front.DEFAULT_DAMPINGS if self.dampings is None else axis_values(self.dampings)
        ctls = front.DEFAULT_CONTROLLERS if self.controllers is None else self.controllers
        return {"seeds": n_seeds, "runs per seed": len(currents) + len(dampings) + len(ctls)}

    def count(self) -> int:
        return math.prod(self.axis_sizes().values())


Job = Annotated[SimulateJob | FrontJob, Field(discriminator="kind")]


class CampaignModel(_Strict):
    name: str = "campaign"
    description: str = ""
    jobs: list[Job] = Field(min_length=1)

    @model_validator(mode="after")
    def _unique_names(self) -> CampaignModel:
        seen: set[str] = set()
        for k, job in enumerate(self.jobs):
            if job.name in seen:
                raise ValueError(f"jobs.{k}.name: {job.name!r} is used by an earlier job")
            seen.add(job.name)
        return self


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file; paths in it already resolved against its directory."""

    model: CampaignModel
    source: str

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def jobs(self) -> list[SimulateJob | FrontJob]:
        return list(self.model.jobs)

    def job_counts(self) -> dict[str, int]:
        return {job.name: job.count() for job in self.jobs}

    def count(self) -> int:
        return sum(self.job_counts().values())

    def runs(self) -> Iterator[tuple[str, str, Any]]:
        """Every ``(job name, job kind, RunSpec)`` of the campaign, lazily (job by job)."""
        for job in self.jobs:
            if isinstance(job, SimulateJob):
                yield from ((job.name, job.kind, s) for s in iter_simulate(job))
            else:
                yield from ((job.name, job.kind, s) for s in front_job_specs(job))


def iter_simulate(job: SimulateJob) -> Iterator[Any]:
    """The runs of a ``simulate`` job, in the order of the axes (seed and perturbation last)."""
    from semiactive.hil_sim.evaluate import Perturbation, RunSpec

    perts = [Perturbation(**p) for p in job.perturbations()]
    for scenario, vehicle, damper, (preset, setting), seed, pert in itertools.product(
        axis_values(job.scenario),
        axis_values(job.vehicle),
        axis_values(job.damper),
        job.controllers(),
        axis_values(job.seed),
        perts,
    ):
        yield RunSpec(
            scenario=scenario,
            vehicle=vehicle,
            damper=damper,
            controller=preset,
            setting=setting,
            seed=seed,
            perturbation=pert,
            config=job.config,
            corner=job.corner,
        )


def front_job_specs(job: FrontJob) -> list[Any]:
    """The runs of a ``front`` job (:func:`semiactive.hil_sim.front.front_specs`)."""
    from semiactive.hil_sim import front
    from semiactive.hil_sim.evaluate import Perturbation

    return front.front_specs(
        job.scenario,
        job.vehicle,
        job.damper,
        job.seed_values(),
        job.controllers if job.controllers is not None else front.DEFAULT_CONTROLLERS,
        currents=axis_values(job.currents) if job.currents is not None else front.DEFAULT_CURRENTS,
        dampings=axis_values(job.dampings) if job.dampings is not None else front.DEFAULT_DAMPINGS,
        perturbation=Perturbation(**job.perturbation),
        config=job.config,
    )


def job_specs(job: SimulateJob | FrontJob) -> Sequence[Any]:
    if isinstance(job, SimulateJob):
        # counted without building 10 000 objects
        return range(job.count())
    return front_job_specs(job)


def _resolve(value: str, base: Path, *, scenario: bool) -> str:
    """A path relative to the campaign file made absolute; names (``rough``) kept as they are."""
    looks_like_path = "/" in value or value.endswith((".yaml", ".yml"))
    if not looks_like_path and scenario:
        return value
    p = Path(value).expanduser()
    return str(p if p.is_absolute() else (base / p).resolve())


def _resolved(data: Any, base: Path) -> Any:
    if not isinstance(data, dict) or not isinstance(data.get("jobs"), list):
        return data
    jobs = []
    for job in data["jobs"]:
        if isinstance(job, dict):
            job = dict(job)
            sc = job.get("scenario")
            if isinstance(sc, str):
                job["scenario"] = _resolve(sc, base, scenario=True)
            elif isinstance(sc, list):
                job["scenario"] = [
                    _resolve(s, base, scenario=True) if isinstance(s, str) else s for s in sc
                ]
            if isinstance(job.get("config"), str):
                job["config"] = _resolve(job["config"], base, scenario=False)
        jobs.append(job)
    return {**data, "jobs": jobs}


def _format_errors(source: str, err: ValidationError) -> str:
    """One line per problem, ``file: key.path: message``, union tags left out of the path."""
    lines = []
    for e in err.errors():
        loc = [str(p) for p in e["loc"]]
        # jobs.N.<kind>.x: the job kind tag is not a key of the file
        if len(loc) > 2 and loc[0] == "jobs" and loc[2] in ("simulate", "front"):
            del loc[2]
        path = ".".join(p for p in loc if not p.startswith("<")) or "(top level)"
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        elif e["type"] == "missing":
            msg = "required key missing"
        elif e["type"] in ("union_tag_invalid", "union_tag_not_found") and "kind" in str(
            e.get("ctx", {}).get("discriminator", "")
        ):
            path += ".kind"
            tag = e.get("ctx", {}).get("tag")
            msg = f"job kind must be simulate or front (got {tag!r})" if tag else "required key"
        elif e["type"] == "union_tag_invalid":
            msg = "expected a value or a list (a range {start, stop, step} only for numbers)"
        elif "input" in e and e["type"] != "value_error":
            inp = e["input"]
            if not isinstance(inp, dict | list):
                msg = f"{msg} (got {inp!r})"
        problem = e.get("ctx", {}).get("error")
        if isinstance(problem, FieldProblem):
            path = f"{path}.{problem.field}" if path != "(top level)" else problem.field
        lines.append(f"{source}: {path}: {msg.removeprefix('Value error, ')}")
    return "\n".join(lines)


def parse_campaign(data: Any, source: str = "<memory>", base: Path | None = None) -> Campaign:
    """Validate a parsed campaign document (schema, then the names it refers to)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: (top level): expected a mapping, got {type(data).__name__}")
    try:
        model = CampaignModel.model_validate(_resolved(data, base or Path.cwd()))
    except ValidationError as err:
        raise ConfigError(_format_errors(source, err)) from None
    campaign = Campaign(model, source)
    _check_size(campaign)  # before anything is built from the axes
    _check_references(campaign)
    return campaign


def _check_size(campaign: Campaign) -> None:
    """At most :data:`MAX_RUNS` runs in all, counted from the axis sizes; the error says the
    count and the axes it is the product of."""
    total = 0
    for k, job in enumerate(campaign.jobs):
        n = job.count()
        total += n
        if n > MAX_RUNS:
            axes = " x ".join(f"{name} {size}" for name, size in job.axis_sizes().items())
            raise ConfigError(
                f"{campaign.source}: jobs.{k} ({job.name}): {n:.3g} runs ({axes}), more than "
                f"{MAX_RUNS}: shorten an axis"
            )
    if total > MAX_RUNS:
        raise ConfigError(f"{campaign.source}: {total} runs in all: more than {MAX_RUNS}")


def load_campaign(path: str | Path) -> Campaign:
    """Load and validate a campaign file (every error a :class:`ConfigError` naming it)."""
    p = Path(path)
    return parse_campaign(load_yaml(p), source=str(p), base=p.resolve().parent)


def _known_dampers() -> list[str]:
    from semiactive.control.damper_model import DAMPER_VARIANTS

    # default: the config's map and the simulator's default model (evaluate's meaning)
    return ["default", *DAMPER_VARIANTS]


def _check_references(campaign: Campaign) -> None:
    """Scenarios and configs load, damper variants exist, every controller entry makes a valid
    RunSpec (preset known, a setting where it needs one), a front job's runs can be built:
    checked here, before anything runs or is written, with the key path of the value."""
    from semiactive.config import load_config
    from semiactive.hil_sim.evaluate import RunSpec
    from semiactive.hil_sim.scenario import load_scenario

    src = campaign.source
    dampers = _known_dampers()
    for k, job in enumerate(campaign.jobs):
        where = f"{src}: jobs.{k}"
        scenarios = axis_values(job.scenario)
        for i, sc in enumerate(scenarios):
            try:
                load_scenario(sc)
            except ConfigError as exc:
                at = "scenario" if isinstance(job.scenario, str) else f"scenario.{i}"
                raise ConfigError(f"{where}.{at}: {exc}") from None
        if job.config is not None:
            try:
                load_config(job.config)
            except ConfigError as exc:
                raise ConfigError(f"{where}.config: {exc}") from None
        for i, d in enumerate(axis_values(job.damper)):
            if d not in dampers:
                at = "damper" if isinstance(job.damper, str) else f"damper.{i}"
                raise ConfigError(
                    f"{where}.{at}: unknown damper variant {d!r} (known: {', '.join(dampers)})"
                )
        if isinstance(job, SimulateJob):
            entries = axis_values(job.controller)
            for i, c in enumerate(entries):
                ctl = ControllerAxis(preset=c) if isinstance(c, str) else c
                at = f"controller.{i}" if isinstance(job.controller, list) else "controller"
                for setting in axis_values(ctl.setting):
                    try:
                        RunSpec(scenarios[0], "quarter", "default", ctl.preset, setting, 0)
                    except ValueError as exc:
                        raise ConfigError(f"{where}.{at}: {exc}") from None
        else:
            try:
                front_job_specs(job)
            except (ValueError, TypeError) as exc:
                raise ConfigError(f"{where}: {exc}") from None
