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
``refrig --help`` stays quick.

One error path serves every command (:func:`run_command`), so a new command gets it for free:

* a ``ValueError`` raised by ``run`` (bad input, ``refrig.errors.ValidRegionError``, and
  ``refrig.errors.UserCodeError`` for a fault inside a user's controller or plant, which names
  the class, the method, the time and the exception) and an ``OSError`` (a file that cannot be
  read or written, a full disk) are reported as one line, exit code 2;
* Ctrl-C (``KeyboardInterrupt``) is reported as one line, exit code 130; SIGTERM is handled
  as Ctrl-C (:func:`refrig.processes.handle_termination`, installed by :func:`main`: the same
  clean-up, no worker, lock or temporary left), one line, exit code 143;
* a stream output whose reader stopped reading (``--out /dev/stdout | head``) is one line,
  exit code 141 (128 + SIGPIPE);
* any other exception is a bug in refrig: one line, exit code 1 (and 1 only: a command's own
  answer has its own code, e.g. 4 when ``refrig scenario check`` finds the margin rule broken);
* usage errors found by argparse also exit with 2;
* a plant of ``--plant-params`` that cannot hold the scenario's initial references is reported
  by the command itself as one line, exit code 3 (``refrig.cli.run.EXIT_UNREACHABLE``);
* warnings are printed as one line each (``refrig: warning: ...``).

Tracebacks are shown only with ``--debug`` (before or after the command's name). Commands write
their files only after the work succeeded, atomically (``refrig.files``), so none of these
endings leaves a file written or a temporary file behind. Every command declares the files it
reads and writes to one :class:`refrig.files.CommandFiles` before any work and before any user
code runs: no output is an input or another output, a stream (``/dev/null``, ``/dev/stdout``, a
FIFO) is written to and never replaced, output paths are absolute (a controller's ``os.chdir``
cannot move them), and an input is a regular file of bounded size.
"""

from __future__ import annotations

import argparse
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import refrig.cli.data as cli_data
import refrig.cli.evaluate as cli_evaluate
import refrig.cli.identify as cli_identify
import refrig.cli.plant as cli_plant
import refrig.cli.run as cli_run
import refrig.cli.scenario as cli_scenario
import refrig.cli.select as cli_select
import refrig.cli.tune as cli_tune
from refrig import __version__
from refrig.errors import describe, one_line
from refrig.processes import EXIT_TERMINATED, Terminated, handle_termination

#: Exit code for usage errors and for bad input reported by a command (argparse's convention).
EXIT_USAGE = 2
#: Exit code after Ctrl-C (128 + SIGINT, the shell's convention).
EXIT_INTERRUPTED = 130
#: Exit code for an unexpected exception (a bug in refrig).
EXIT_BUG = 1
#: Exit code when the reader of a stream output stopped reading (128 + SIGPIPE, the shell's
#: convention: ``refrig simulate --out /dev/stdout | head``).
EXIT_BROKEN_PIPE = 141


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
            cli_run.add_simulate_arguments, cli_run.run_simulate),
    Command("benchmark", "Compare a controller with reference controllers: indices and J",
            cli_run.add_benchmark_arguments, cli_run.run_benchmark),
    Command("steady-state", "Steady state of the plant: outputs and cycle variables (table, JSON)",
            cli_plant.add_steady_state_arguments, cli_plant.run_steady_state),
    Command("step-response", "Open-loop step of one input from the nominal point, as CSV",
            cli_plant.add_step_response_arguments, cli_plant.run_step_response),
    Command("calibrate", "Recompute the calibrated plant parameters; write them to the file",
            cli_plant.add_calibrate_arguments, cli_plant.run_calibrate),
    Command("plant", "Plant variants: write the variant of a seed as a parameter file (sample)",
            cli_plant.add_plant_arguments, cli_plant.run_plant),
    Command("identify", "Identify the 4th-order model from step experiments; write it to data/",
            cli_identify.add_arguments, cli_identify.run),
    Command("scenario", "Random scenarios (random), the margin rule (check), the validation set",
            cli_scenario.add_arguments, cli_scenario.run),
    Command("data", "Regenerate data/: baselines, model, variants, scenarios, the studies",
            cli_data.add_arguments, cli_data.run),
    Command("evaluate", "A controller on the benchmark suite (scenario sets, noise seeds, plant "
            "variants) against C1 and C2, summarized", cli_evaluate.add_arguments,
            cli_evaluate.run),
    Command("tune", "Search a controller's parameters with Optuna (resumable, local or on Dask)",
            cli_tune.add_arguments, cli_tune.run),
    Command("tune-validate", "Paper, guideline and tuned rmpc parameters on the validation "
            "scenarios", cli_tune.add_validate_arguments, cli_tune.run_validate),
    Command("tune-front", "The trials good on one scenario, run on others (overfitting check)",
            cli_tune.add_front_arguments, cli_tune.run_front),
    Command("tune-select", "Choose among a search's best trials on the selection set",
            cli_select.add_arguments, cli_select.run),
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
    parser.add_argument("--debug", action="store_true", default=False,
                        help="show the traceback of an error (for reporting a bug)")
    if commands:
        subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
        for command in commands:
            sub = subparsers.add_parser(
                command.name, help=command.help, description=command.help
            )
            command.add_arguments(sub)
            _accept_debug(sub)
            sub.set_defaults(_command=command)
    return parser


def _accept_debug(parser: argparse.ArgumentParser) -> None:
    """Let ``--debug`` come after a command's name, and after an action's name too
    (``refrig scenario check X --debug``); SUPPRESS keeps the value given before it."""
    if "--debug" not in parser._option_string_actions:  # unless the command has its own
        parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                            help="show the traceback of an error (for reporting a bug)")
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                _accept_debug(sub)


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
    with handle_termination():  # SIGTERM: the clean-up and the one line of Ctrl-C, exit 143
        return run_command(command.name, command.run, args, debug=bool(args.debug))


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"refrig: warning: {one_line(str(message))}", file=sys.stderr if file is None else file)


def run_command(name: str, run: Callable[[argparse.Namespace], int | None],
                args: argparse.Namespace, debug: bool = False) -> int:
    """Run one command with the error path of the module docstring.

    Parameters
    ----------
    name : str
        The command's name, for the messages.
    run : callable
        ``run(args)``.
    args : argparse.Namespace
        Its arguments.
    debug : bool
        Print the traceback before the one-line message.

    Returns
    -------
    int
        The command's exit code (0 if it returned ``None``), 2 for bad input, a fault in user
        code or an OS error, 130 after Ctrl-C, 143 after SIGTERM, 1 for any other exception.
    """
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            code = run(args)
        except KeyboardInterrupt as exc:
            if debug:
                traceback.print_exc()
            if isinstance(exc, Terminated):
                print(f"refrig {name}: terminated (SIGTERM); nothing written", file=sys.stderr)
                return EXIT_TERMINATED
            print(f"refrig {name}: interrupted (Ctrl-C); nothing written", file=sys.stderr)
            return EXIT_INTERRUPTED
        except BrokenPipeError:
            _quiet_stdout()
            print(f"refrig {name}: the reader of an output stream stopped reading (broken pipe); "
                  "the stream has a part of the output", file=sys.stderr)
            return EXIT_BROKEN_PIPE
        except (ValueError, OSError) as exc:
            if debug:
                traceback.print_exc()
            print(f"refrig {name}: error: {_message(exc)}", file=sys.stderr)
            return EXIT_USAGE
        except Exception as exc:  # noqa: BLE001 - a bug: still one line, traceback on --debug
            if debug:
                traceback.print_exc()
            print(f"refrig {name}: internal error: {describe(exc)} (run again with --debug for "
                  "the traceback, and please report it)", file=sys.stderr)
            return EXIT_BUG
    return 0 if code is None else int(code)


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that flushing it at exit into a closed pipe is silent."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout without a descriptor (captured in a test)
        pass


def _message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename else ""
        return one_line(f"{where}{exc.strerror}")
    return one_line(str(exc)) or type(exc).__name__
