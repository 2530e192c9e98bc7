"""The ``refrig`` command line (also ``python -m refrig``).

Subcommands are registered in :data:`COMMANDS`. To add one, write two plain functions next to the
code they drive and append a :class:`Command` here::

    def add_arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--seconds", type=float, default=1400.0, help="run length, s")

    def run(args: argparse.Namespace) -> int:
        ...            # print results; raise ValueError on bad input
        return 0

    COMMANDS.append(Command("simulate", "Simulate the plant ...", add_arguments, run))

Import heavy libraries (CasADi, CoolProp) inside ``run`` or in the command's own module, so that
``refrig --help`` stays quick. A ``ValueError`` raised by ``run`` (which includes
``refrig.errors.ValidRegionError``) is reported as a one-line error and exit code 2, without a
traceback; usage errors found by argparse also exit with 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import refrig.cli.bench as cli_bench
import refrig.cli.identify as cli_identify
import refrig.cli.plant as cli_plant
import refrig.cli.scenario as cli_scenario
import refrig.cli.tune as cli_tune
from refrig import __version__

#: Exit code for usage errors and for bad input reported by a command (argparse's convention).
EXIT_USAGE = 2


@dataclass(frozen=True)
class Command:
    """One subcommand of ``refrig``.

    Parameters
    ----------
    name : str
        The word typed after ``refrig``.
    help : str
        One line shown by ``refrig --help``.
    add_arguments : callable
        ``add_arguments(parser)`` adds the subcommand's options to its own parser.
    run : callable
        ``run(args) -> int`` does the work and returns the exit code (``None`` means 0).
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int | None]


#: The registered subcommands, in the order ``refrig --help`` lists them.
COMMANDS: list[Command] = [
    Command("simulate", "Run a controller over a scenario and write the record as CSV",
            cli_bench.add_simulate_arguments, cli_bench.run_simulate),
    Command("benchmark", "Compare a controller with reference controllers: indices and J",
            cli_bench.add_benchmark_arguments, cli_bench.run_benchmark),
    Command("steady-state", "Steady state of the plant: outputs and cycle variables (table, JSON)",
            cli_plant.add_steady_state_arguments, cli_plant.run_steady_state),
    Command("step-response", "Open-loop step of one input from the nominal point, as CSV",
            cli_plant.add_step_response_arguments, cli_plant.run_step_response),
    Command("calibrate", "Recompute the calibrated plant parameters; write them to the file",
            cli_plant.add_calibrate_arguments, cli_plant.run_calibrate),
    Command("identify", "Identify the 4th-order model from step experiments; write it to data/",
            cli_identify.add_arguments, cli_identify.run),
    Command("scenario", "Random scenarios (random), the margin rule (check), the validation set",
            cli_scenario.add_arguments, cli_scenario.run),
    Command("tune", "Search a controller's parameters with Optuna (resumable, local or on Dask)",
            cli_tune.add_arguments, cli_tune.run),
    Command("tune-validate", "Paper, guideline and tuned rmpc parameters on the validation "
            "scenarios", cli_tune.add_validate_arguments, cli_tune.run_validate),
]


def build_parser(commands: Sequence[Command]) -> argparse.ArgumentParser:
    """Build the argument parser for the given subcommands.

    Parameters
    ----------
    commands : sequence of Command
        The subcommands to offer.

    Returns
    -------
    argparse.ArgumentParser
        The parser; a parsed namespace carries the chosen :class:`Command` as ``_command``.
    """
    parser = argparse.ArgumentParser(
        prog="refrig",
        description=(
            "MPC with a conditional integral on an open re-creation of the PID2018 "
            "refrigeration benchmark."
        ),
    )
    parser.add_argument("--version", action="version", version=f"refrig {__version__}")
    if commands:
        subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
        for command in commands:
            sub = subparsers.add_parser(
                command.name, help=command.help, description=command.help
            )
            command.add_arguments(sub)
            sub.set_defaults(_command=command)
    return parser


def main(argv: Sequence[str] | None = None, commands: Sequence[Command] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program name; ``sys.argv[1:]`` if omitted.
    commands : sequence of Command, optional
        The subcommands; :data:`COMMANDS` if omitted (tests pass their own).

    Returns
    -------
    int
        The exit code: 0 on success, 2 on a usage error or a ``ValueError`` from the command.
    """
    commands = COMMANDS if commands is None else commands
    parser = build_parser(commands)
    args = parser.parse_args(argv)  # exits with 2 on usage errors, 0 after --help/--version
    command = getattr(args, "_command", None)
    if command is None:
        parser.print_help(sys.stderr)
        print("refrig: error: a command is required", file=sys.stderr)
        return EXIT_USAGE
    try:
        code = command.run(args)
    except ValueError as exc:
        print(f"refrig {command.name}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return 0 if code is None else int(code)
