"""The ``semiactive`` command: one entry point, one subcommand module per layer.

Each layer registers its own subcommands (``register(subparsers)``) so that this file stays a
table of contents. Command modules import their heavy dependencies inside the handlers, so
``semiactive --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence

from semiactive import __version__
from semiactive.atomic import protect_inputs, refuse_overwriting_inputs, refuse_special_outputs
from semiactive.errors import UserError

# (module, purpose) in the order they appear in --help.
COMMAND_MODULES: tuple[str, ...] = (
    "semiactive.daemon.cli",  # run, config check
    "semiactive.hil_sim.cli",  # sim
    "semiactive.hil.cli",  # hil
    "semiactive.calibration.cli",  # calibrate
    "semiactive.analysis.cli",  # analyze
    "semiactive.firmware_interface.cli",  # dbc
    "semiactive.logtools.cli",  # replay, log
)

# Layers above add subcommands to a lower layer's command: (module, command module) where the
# command module's register() returned its subparsers action and the module's
# extend(action) adds to it. The lower layer never imports the upper one.
COMMAND_EXTENSIONS: tuple[tuple[str, str], ...] = (
    ("semiactive.campaign.cli", "semiactive.hil_sim.cli"),  # sim campaign (and sim front)
)

Handler = Callable[[argparse.Namespace], int]

OUTPUT_DESTS = frozenset({"output", "out", "store", "log_dir"})
"""The argparse ``dest`` of every option that names a file or directory a command writes. Every
other file named on the command line is an input: no output may be one (issue 14 item 7), and
tests/unit/test_output_is_input.py checks each subcommand's options against this set."""


def _inputs_and_outputs(args: argparse.Namespace) -> tuple[list[object], list[object]]:
    """(every value that could name an input file, the values of the output options)."""
    outputs, inputs = [], []
    for dest, value in vars(args).items():
        if dest in OUTPUT_DESTS:
            outputs.append(value)
        elif dest != "handler" and not callable(value):
            inputs.append(value)
    return inputs, outputs


def _cmd_version(args: argparse.Namespace) -> int:
    print(f"semiactive {__version__}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="semiactive",
        description="Adaptive semi-active suspension: the controller daemon, the simulated "
        "vehicle, HIL runs, damper calibration and frequency-domain analysis.",
    )
    parser.add_argument("--version", action="version", version=f"semiactive {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("version", help="print the version")
    p.set_defaults(handler=_cmd_version)

    actions = {name: importlib.import_module(name).register(sub) for name in COMMAND_MODULES}
    for name, parent in COMMAND_EXTENSIONS:
        importlib.import_module(name).extend(actions[parent])
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        inputs, outputs = _inputs_and_outputs(args)
        # before any work: a long fit refused at its end would waste the user's time
        refuse_overwriting_inputs(outputs, inputs)
        refuse_special_outputs(outputs)  # never replace a device node or a FIFO
        # and during it: nothing written through semiactive.atomic (also into an output
        # directory) may replace a file this command reads
        with protect_inputs(inputs):
            return handler(args)
    except UserError as exc:
        print(f"semiactive: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("semiactive: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
