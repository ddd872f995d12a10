"""The damper map file: YAML calibration files and the built-in maps, read and written.

Format (``format: semiactive-damper-map``, ``version: 1``, docs/control.md): units, the sign
convention, ``velocity_grid`` [m/s], ``current_grid`` [A], ``force`` [N] (one row per current),
``provenance``, ``fit_quality`` and ``warnings``. :func:`parse_damper_map` checks it field by
field; the map's own invariants (grids, signs, monotone in current) are checked by
:class:`~semiactive.control.damper_map.DamperMap`, so every problem is one
:class:`~semiactive.control.damper_map.DamperMapError` naming the file and the field.

The format lives here, next to :mod:`semiactive.recording` (the log format), so that
:mod:`semiactive.control` keeps the map and its inverse and does no I/O. Files are used outside
the control cycle only: at start-up, on SIGHUP (off the loop), by the calibration tools.

:func:`damper_map_for` is the one loader of a config's ``vehicle.damper_map``.
``python -m semiactive.damper_file`` regenerates ``builtin:default`` from the analytic model
(:func:`default_damper_yaml`); a unit test checks the shipped file equals that output.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from functools import cache
from pathlib import Path
from typing import Any

from semiactive.atomic import write_text_atomic
from semiactive.config import BUILTIN_PREFIX, Config, builtin_file, read_text
from semiactive.control.damper_map import DamperMap, DamperMapError
from semiactive.control.damper_model import (
    DEFAULT_DAMPER_VARIANT,
    MRDamperCharacteristic,
    MRDamperParameters,
    damper_variant,
    default_current_grid,
    default_velocity_grid,
    map_from_model,
)

FORMAT_NAME = "semiactive-damper-map"
FORMAT_VERSION = 1
UNITS = {"velocity": "m/s", "current": "A", "force": "N"}
SIGN_CONVENTION = (
    "force is the damper force Fd on the sprung mass; velocity is the rattle velocity "
    "d/dt(zs - zu), + = extension; so Fd <= 0 for velocity > 0 (docs/architecture.md)"
)
BUILTIN_DEFAULT_PATH = Path(__file__).resolve().parent / "data" / "default_damper.yaml"
_BUILTINS = {"default": BUILTIN_DEFAULT_PATH}


def _fmt(x: float, decimals: int | None = None) -> str:
    if decimals is not None:
        s = f"{x:.{decimals}f}"
        return "0.0" if float(s) == 0.0 else s
    return repr(float(x))


def damper_map_to_yaml(
    dmap: DamperMap,
    *,
    provenance: Mapping[str, Any],
    fit_quality: Mapping[str, Any],
    warnings: Sequence[str] = (),
    force_decimals: int = 3,
) -> str:
    """The calibration file text for ``dmap`` (deterministic: same input, same bytes)."""
    import yaml

    if not isinstance(provenance, Mapping):
        raise DamperMapError("provenance: must be a mapping")
    if not isinstance(fit_quality, Mapping):
        raise DamperMapError("fit_quality: must be a mapping")
    if isinstance(warnings, str) or not all(isinstance(w, str) for w in warnings):
        raise DamperMapError("warnings: must be a list of strings")

    def block(key: str, value: Any) -> str:
        return yaml.safe_dump({key: value}, sort_keys=False, default_flow_style=None, width=100)

    rows = [
        "  - [" + ", ".join(_fmt(x, force_decimals) for x in row) + "]"
        for row in dmap.force_table.tolist()
    ]
    parts = [
        "# MR damper map Fd(velocity, current); see docs/control.md for the format.\n",
        f"format: {FORMAT_NAME}\n",
        f"version: {FORMAT_VERSION}\n",
        block("units", dict(UNITS)),
        f"sign_convention: {json.dumps(SIGN_CONVENTION)}\n",
        "velocity_grid: [" + ", ".join(_fmt(x) for x in dmap.velocity_grid.tolist()) + "]\n",
        "current_grid: [" + ", ".join(_fmt(x) for x in dmap.current_grid.tolist()) + "]\n",
        "force:  # one row per current_grid entry, one value per velocity_grid entry [N]\n",
        "\n".join(rows) + "\n",
        block("provenance", dict(provenance)),
        block("fit_quality", dict(fit_quality)),
        block("warnings", list(warnings)),
    ]
    return "".join(parts)


def save_damper_map(
    dmap: DamperMap,
    path: str | Path,
    *,
    provenance: Mapping[str, Any],
    fit_quality: Mapping[str, Any],
    warnings: Sequence[str] = (),
) -> None:
    """Write ``dmap`` as a version-1 calibration file, atomically
    (:func:`semiactive.atomic.write_text_atomic`: mode kept, fsynced; an
    :class:`~semiactive.atomic.OutputError` if it cannot be written).

    ``provenance``: created (ISO time), tool, inputs (files with sha256), time ranges, sample
    counts; ``fit_quality``: residual RMS per current, velocity range covered. The text is
    checked by loading it back before it replaces ``path``, so a bad map never lands on disk.
    """
    p = Path(path)
    text = damper_map_to_yaml(
        dmap, provenance=provenance, fit_quality=fit_quality, warnings=warnings
    )
    parse_damper_map(_safe_load(text, str(p)), str(p))
    write_text_atomic(p, text)


def _safe_load(text: str, source: str) -> Any:
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # C parser when available: ~10x faster
    try:
        return yaml.load(text, Loader=loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise DamperMapError(f"{source}: invalid YAML{where}: {problem}") from None


_REQUIRED = (
    "format",
    "version",
    "units",
    "sign_convention",
    "velocity_grid",
    "current_grid",
    "force",
    "provenance",
    "fit_quality",
)


def parse_damper_map(data: Any, source: str = "<memory>") -> DamperMap:
    """Validate an already-parsed calibration document (see :func:`load_damper_map`)."""
    if not isinstance(data, Mapping):
        raise DamperMapError(
            f"{source}: (top level): expected a mapping with format: {FORMAT_NAME}, "
            f"got {type(data).__name__}"
        )
    if data.get("format") != FORMAT_NAME:
        got = data.get("format", "nothing")
        raise DamperMapError(f"{source}: format: must be {FORMAT_NAME!r} (got {got!r})")
    if "version" not in data:
        raise DamperMapError(f"{source}: version: required key missing")
    version = data["version"]
    if isinstance(version, bool) or version != FORMAT_VERSION:
        raise DamperMapError(
            f"{source}: version: unsupported version {version!r} (this program reads "
            f"version {FORMAT_VERSION})"
        )
    for key in _REQUIRED:
        if key not in data:
            raise DamperMapError(f"{source}: {key}: required key missing")
    unknown = sorted(set(data) - {*_REQUIRED, "warnings"})
    if unknown:
        raise DamperMapError(f"{source}: {unknown[0]}: unknown key")
    units = data["units"]
    if not isinstance(units, Mapping) or dict(units) != UNITS:
        raise DamperMapError(
            f"{source}: units: must be {{velocity: m/s, current: A, force: N}} (got {units!r})"
        )
    if not isinstance(data["sign_convention"], str):
        raise DamperMapError(f"{source}: sign_convention: must be text")
    for key in ("provenance", "fit_quality"):
        if not isinstance(data[key], Mapping):
            raise DamperMapError(f"{source}: {key}: must be a mapping")
    warnings = data.get("warnings", [])
    if warnings is None:
        warnings = []
    if not isinstance(warnings, list) or not all(isinstance(w, str) for w in warnings):
        raise DamperMapError(f"{source}: warnings: must be a list of strings")
    return DamperMap(
        data["velocity_grid"],
        data["current_grid"],
        data["force"],
        source=source,
        provenance=data["provenance"],
        fit_quality=data["fit_quality"],
        warnings=warnings,
    )


def load_damper_map(path: str | Path) -> DamperMap:
    """Load a calibration file, or ``builtin:default`` (the shipped analytic-model map).

    Rejects wrong format/version, missing or unknown fields, non-finite values, grids that are
    not strictly increasing, shape mismatches, forces with the sign of the velocity or not
    monotone in current, negative currents; the :class:`DamperMapError` names file and field.
    """
    name = str(path)
    if builtin_file(name, _BUILTINS, "damper map", DamperMapError) is not None:
        return _load_builtin(name)
    return _load_file(Path(path))


def damper_map_path(ref: str | Path) -> Path:
    """The file a damper map reference (``builtin:NAME`` or a path) is read from."""
    return builtin_file(str(ref), _BUILTINS, "damper map", DamperMapError) or Path(ref)


def _load_file(p: Path) -> DamperMap:
    text = read_text(p, "a damper map YAML file", DamperMapError)
    return parse_damper_map(_safe_load(text, str(p)), str(p))


@cache
def _load_builtin(ref: str) -> DamperMap:
    dmap = _load_file(_BUILTINS[ref.removeprefix(BUILTIN_PREFIX)])
    dmap.source = ref
    return dmap


def damper_map_for(cfg: Config) -> DamperMap:
    """The damper map named by ``cfg.vehicle.damper_map`` (``builtin:NAME`` or a path relative
    to the config file): the one loader of a config's calibration."""
    return load_damper_map(cfg.resolve_ref(cfg.vehicle.damper_map))


def default_damper_map() -> DamperMap:
    """The shipped map ``builtin:default`` (tabulated :mod:`semiactive.control.damper_model`)."""
    return load_damper_map(BUILTIN_PREFIX + "default")


def default_damper_yaml(params: MRDamperParameters | None = None) -> str:
    """The exact text of ``semiactive/data/default_damper.yaml`` (deterministic).

    ``params=None`` is the nominal map of :data:`DEFAULT_DAMPER_VARIANT`."""
    if params is None:
        params = damper_variant(DEFAULT_DAMPER_VARIANT).params
    model = MRDamperCharacteristic(params)
    dmap = map_from_model(model, default_velocity_grid(), default_current_grid())
    provenance = {
        "created": "generated (deterministic, no timestamp)",
        "tool": "python -m semiactive.damper_file",
        "model": "MRDamperCharacteristic (semiactive/control/damper_model.py)",
        "parameters": asdict(model.params),
        "inputs": [],
    }
    fit_quality = {
        "method": "exact tabulation of the analytic model, forces rounded to 0.001 N",
        "residual_rms": [0.0] * len(dmap.current_grid),
        "velocity_range": [float(dmap.velocity_grid[0]), float(dmap.velocity_grid[-1])],
    }
    return damper_map_to_yaml(dmap, provenance=provenance, fit_quality=fit_quality, warnings=[])


def write_default_damper_map(path: Path = BUILTIN_DEFAULT_PATH) -> Path:
    """Regenerate the shipped default map file (atomically); returns the path written."""
    return write_text_atomic(path, default_damper_yaml())


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m semiactive.damper_file",
        description="Regenerate the built-in damper map (builtin:default) from the analytic "
        "MR damper model, or check that the shipped file is up to date.",
    )
    parser.add_argument(
        "--check", action="store_true", help="only compare; exit 1 if the file differs"
    )
    parser.add_argument("--out", type=Path, default=BUILTIN_DEFAULT_PATH, help="file to write")
    args = parser.parse_args(argv)
    if args.check:
        same = args.out.exists() and args.out.read_text(encoding="utf-8") == default_damper_yaml()
        print(f"{args.out}: {'up to date' if same else 'differs from the model'}")
        return 0 if same else 1
    print(f"wrote {write_default_damper_map(args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
