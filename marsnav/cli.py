"""The ``marsnav`` command, and its one error path.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int``; modules are imported only when their subcommand runs, so ``marsnav --help``
is instant and a subcommand's heavy dependencies (torch, MuJoCo, rclpy, Ray) load only when used.
Every subcommand takes ``--config FILE``: the system configuration (YAML or JSON) it runs with.
``run`` finds the command line it was started with in ``args.command_line`` (``("marsnav", CMD, ...)``).

**Errors.** Every error a user sees is one line on stderr, ``marsnav CMD: ...``, naming what to
fix; never a traceback (``MARSNAV_DEBUG=1`` re-raises unexpected exceptions for one). Exit codes:

* 0: the command did its job (``sim``: the rover reached the target; ``evaluate``: no episode
  collided or left the map);
* 1: a run that ended badly (a collision, leaving the map or a timeout in ``sim``; a collision or
  leaving the map in ``evaluate``), an input file that is missing, unreadable or refused (a
  policy that is not a plain export or, with trusted keys, not signed by one: ``policy file
  refused: ...``; a corrupt shard), or an unexpected failure;
* 2: a usage or configuration error: a bad command line (``marsnav`` alone, an unknown flag, a
  value out of range such as ``--seed -1``), a configuration that cannot run
  (:class:`~marsnav.env.config.ConfigError`), a world that does not match the configuration, an
  ``--out`` that cannot be written, an optional dependency the install lacks (the line names the
  module and the extra that brings it, :data:`OPTIONAL_MODULES`);
* 128 + signal number (130, 143): interrupted by SIGINT or SIGTERM; whatever was finished is
  kept (``verify --resume`` continues a campaign).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import math
import os
import signal
import stat
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

from marsnav import __version__
from marsnav.env.config import ConfigError, clip, quote
from marsnav.system.reading import file_kind

DEBUG_ENV = "MARSNAV_DEBUG"
"""Set to 1 to get the traceback of an unexpected exception instead of its one-line summary."""
USAGE_EXIT = 2
FAILURE_EXIT = 1

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("marsnav.policy.train_cli", "train a PPO policy (safety filter in the loop by default)"),
    "export": ("marsnav.policy.export_cli", "export an SB3 .zip to the torch-free .npz deployment form"),
    "keygen": ("marsnav.policy.keygen_cli", "make an Ed25519 key pair to sign exported policies"),
    "evaluate": ("marsnav.policy.evaluate_cli", "evaluate a policy on seeded scenarios (JSON summary)"),
    "verify": ("marsnav.verification.cli", "Monte Carlo verification campaign with confidence bounds"),
    "stress": ("marsnav.verification.stress_cli", "sweep one disturbance: a verify campaign per magnitude, "
               "and the envelope"),
    "world": ("marsnav.sdf.cli", "write the Gazebo SDF world for a scenario"),
    "sim": ("marsnav.sim.cli", "run one closed-loop episode in physics (F2)"),
    "deploy": ("marsnav.deploy.cli", "run one episode through the real ROS 2 graph"),
    "plot": ("marsnav.deploy.plot_cli", "redraw the deployment plots from a rover log"),
    "analyze": ("marsnav.analysis.cli", "heading-loop analysis (python-control) and the F0-vs-F1 turning cost"),
    "bench": ("marsnav.benchmarks.cli", "benchmarks, one JSON line each"),
    "report": ("marsnav.report.cli", "write docs/REPORT.md from results/ and models/"),
    "config": ("marsnav.system.cli", "show the effective system configuration (and what it implies)"),
    "demo": ("marsnav.demo", "the main job on the embedded defaults (what `make demo` runs)"),
}

OPTIONAL_MODULES: dict[str, tuple[str, ...]] = {
    "plots": ("matplotlib",),
    "train": ("torch", "stable_baselines3", "gymnasium", "tensorboard"),
    "verify": ("scipy", "osqp", "cvxpy", "z3", "control", "ray", "tqdm"),
    "sim": ("mujoco", "imageio", "imageio_ffmpeg", "PIL"),
    "sign": ("cryptography",),
    "ros": ("rclpy", "std_msgs", "geometry_msgs", "rosgraph_msgs", "rmw_fastrtps_cpp", "ament_package",
            "colcon_core", "colcon_ros", "colcon_python_setup_py"),
}
"""extra of pyproject.toml -> the top-level modules of its own requirements (not of the extras
it includes). The slim install (numpy, PyYAML) lacks them all; a command that imports one of
them says which extra to install instead of failing with a traceback. tests/test_faults.py
keeps this table equal to pyproject.toml's."""


def optional_extra(error: BaseException) -> tuple[str, str] | None:
    """``(module, extra)`` when ``error`` is the import of a module of an extra failing
    (:data:`OPTIONAL_MODULES`), else None."""
    if not isinstance(error, ModuleNotFoundError) or not error.name:
        return None
    top = error.name.partition(".")[0]
    for extra, modules in OPTIONAL_MODULES.items():
        if top in modules:
            return top, extra
    return None


class UsageError(ValueError):
    """A command-line value that cannot be used (exit 2); the message names the flag."""


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived (a ``KeyboardInterrupt``, so every ``finally`` and every
    ``except KeyboardInterrupt`` clean-up runs for both). ``hint`` says what was kept."""

    def __init__(self, signum: int, hint: str = "") -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.hint = hint


# -- checked flag values ---------------------------------------------------------------------
def _converted(text: str, convert: Callable[[str], Any], kind: str) -> Any:
    """``convert(text)``, or the argparse error ``must be KIND, got 'TEXT'``."""
    try:
        return convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {kind}, got {quote(text)}") from None


def _integer(minimum: int, maximum: int | None = None, why: str = "") -> Callable[[str], int]:
    def parse(text: str) -> int:
        value = _converted(text, int, "an integer")
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {quote(value)}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum:,}" + (f" ({why})" if why else "")
                                             + f", got {quote(value)}")
        return value

    return parse


def bounded_int(minimum: int, maximum: int, why: str) -> Callable[[str], int]:
    """argparse ``type=``: an integer in ``[minimum, maximum]``; the error says ``why`` the bound."""
    return _integer(minimum, maximum, why)


def _number(minimum: float, strict: bool) -> Callable[[str], float]:
    def parse(text: str) -> float:
        value = _converted(text, float, "a number")
        if not math.isfinite(value) or value < minimum or (strict and value == minimum):
            relation = ">" if strict else ">="
            raise argparse.ArgumentTypeError(f"must be a finite number {relation} {minimum:g}, got {clip(text)}")
        return value

    return parse


positive_int = _integer(1)
"""argparse ``type=``: an integer ≥ 1 (counts: episodes, workers, shard sizes)."""
non_negative_int = _integer(0)
"""argparse ``type=``: an integer ≥ 0 (seeds: ``numpy.random.default_rng`` refuses negatives)."""
positive_float = _number(0.0, strict=True)
"""argparse ``type=``: a finite number > 0 (durations, rates, radii)."""

FLAG_RULES: dict[str, Callable[[str], Any]] = {
    "seed": non_negative_int,
    "episodes": positive_int,
    "timeout": positive_float,
}
"""Flags every subcommand shares by meaning, checked by name wherever they appear (so a
subcommand cannot forget): a seed is ≥ 0, a number of episodes ≥ 1, a timeout > 0 s."""


def _check_shared_flags(parser: argparse.ArgumentParser) -> None:
    for action in parser._actions:  # noqa: SLF001 - argparse has no public walk over its actions
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            for sub in action.choices.values():
                _check_shared_flags(sub)
        elif action.option_strings and action.dest in FLAG_RULES and action.type in (None, int, float):
            action.type = FLAG_RULES[action.dest]


NAME_MAX_BYTES = 255
"""The longest file or folder name Linux file systems take (``NAME_MAX``), for the message when
the system's own limit cannot be asked (the folder does not exist yet)."""


def _os_reason(error: OSError, path: Path) -> str:
    """Why ``path`` cannot be used, in words (the longest name when a name is too long)."""
    if error.errno == errno.ENAMETOOLONG:
        longest = max(path.parts or (str(path),), key=lambda part: len(os.fsencode(part)))
        size = len(os.fsencode(longest))
        if size > NAME_MAX_BYTES:
            return f"the name {clip(longest, 60)} is {size} bytes, more than a file system takes ({NAME_MAX_BYTES})"
        return f"the path is {len(os.fsencode(path))} bytes, longer than the system takes"
    if error.errno == errno.ENOTDIR:
        return "a part of it is a file, not a folder"
    return error.strerror or str(error)


def _stat(path: Path, flag: str) -> os.stat_result | None:
    """``os.stat(path)``, None when nothing is there, or :class:`UsageError` naming ``flag``."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        return None
    except OSError as error:
        raise UsageError(f"{flag} {clip(str(path))} cannot be used ({_os_reason(error, path)})") from None


def output_dir(path: Path, flag: str = "--out") -> Path:
    """``path`` as an output folder that exists and can be written, or :class:`UsageError`
    naming ``flag`` and the reason (a file, a name too long, not writable), checked before any
    work, so that no result is computed and then lost."""
    info = _stat(path, flag)
    if info is not None and not stat.S_ISDIR(info.st_mode):
        kind = file_kind(info.st_mode) or "a file"
        raise UsageError(f"{flag} {clip(str(path))} is {kind}, not a folder; give a folder (it is created "
                         "if missing)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        # Try a real write: permission bits alone say nothing for root or on a read-only mount.
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as error:
        raise UsageError(f"{flag} {clip(str(path))} cannot be written ({_os_reason(error, path)}); "
                         "choose a writable folder") from None
    return path


def output_file(path: Path, flag: str = "--out", suffix: str | None = None) -> Path:
    """``path`` as a file that can be written (its folder is created), or :class:`UsageError`
    naming ``flag``; with ``suffix`` (``".sdf"``) the name must end in it."""
    info = _stat(path, flag)
    if info is not None and stat.S_ISDIR(info.st_mode):
        raise UsageError(f"{flag} {clip(str(path))} is a folder; give a file name"
                         + (f" ending in {suffix}" if suffix else ""))
    if info is not None and not stat.S_ISREG(info.st_mode):
        raise UsageError(f"{flag} {clip(str(path))} is {file_kind(info.st_mode)}, not a file; give a file name")
    if suffix is not None and path.suffix.lower() != suffix:
        raise UsageError(f"{flag} {clip(str(path))} must end in {suffix}")
    size = len(os.fsencode(path.name))
    if size > NAME_MAX_BYTES:
        raise UsageError(f"{flag} {clip(str(path))} cannot be written (the name {clip(path.name, 60)} is "
                         f"{size} bytes, more than a file system takes ({NAME_MAX_BYTES}))")
    output_dir(path.parent if str(path.parent) else Path("."), flag=f"the folder of {flag}")
    return path


class CommandParser(argparse.ArgumentParser):
    """argparse with one-line errors: ``marsnav CMD: error: ... (see marsnav CMD --help)``, exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(USAGE_EXIT, f"{self.prog}: error: {one_line(message)} (see `{self.prog} --help`)\n")


MAX_LINE_CHARS = 2000
"""The longest error line printed: messages quote user values through
:func:`marsnav.env.config.quote` (a few hundred characters); this cut is the backstop for a
message that quotes something else a user made (an argparse choice, an exception's text)."""


def one_line(text: str) -> str:
    """``text`` on one line (a multi-line message's lines joined with ``; ``), at most
    :data:`MAX_LINE_CHARS` characters."""
    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    return clip("; ".join(lines), MAX_LINE_CHARS) if lines else ""


# -- the command -----------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = CommandParser(
        prog="marsnav",
        description="Safe rover navigation on a 25 x 25 m Mars map: PPO policy, CBF-QP safety "
        "filter, heading controller, Monte Carlo verification, physics and ROS 2 nodes.",
    )
    parser.add_argument("--version", action="version", version=f"marsnav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def command_parser(name: str) -> tuple[argparse.ArgumentParser, Any]:
    """The parser of subcommand ``name`` and its module."""
    module_name, help_text = COMMANDS[name]
    module = importlib.import_module(module_name)
    command = CommandParser(prog=f"marsnav {name}", description=help_text)
    config_help = ("system configuration (YAML or JSON: sections env, rover, filter, disturbance); default: the "
                   "defaults (`marsnav config show` prints them). A policy's training configuration "
                   "may only make its safety settings more conservative, and fills in the settings "
                   "the file leaves out")
    command.add_argument("--config", type=Path, default=None, metavar="FILE", help=config_help)
    module.add_arguments(command)
    for action in command._actions:  # a command with its own subcommands (analyze heading | f1-cost)
        if isinstance(action, argparse._SubParsersAction):
            for subcommand in action.choices.values():  # --config after the subcommand's name too
                subcommand.add_argument("--config", type=Path, default=argparse.SUPPRESS, metavar="FILE",
                                        help=config_help)
    _check_shared_flags(command)
    return command, module


def _raise_interrupted(signum: int, _frame: FrameType | None) -> None:
    raise Interrupted(signum)


def main(argv: list[str] | None = None) -> int:
    """Run ``marsnav ARGV``; returns the exit code (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if not argv or argv[0] not in COMMANDS:
            parser = build_parser()
            if not argv:
                parser.print_help(sys.stderr)
                return USAGE_EXIT
            parser.parse_args(argv)  # --help, --version or an unknown command: exits
            return USAGE_EXIT
        name = argv[0]
        try:
            # Importing the subcommand's module can already need an optional dependency.
            command, module = command_parser(name)
            args = command.parse_args(argv[1:])
            args.command_line = ("marsnav", *argv)  # what a result that records its command quotes
        except (Exception, KeyboardInterrupt) as error:
            return failure_exit(f"marsnav {name}", error)
    except SystemExit as done:  # argparse: --help (0) or a usage error (2, already printed)
        return done.code if isinstance(done.code, int) else USAGE_EXIT
    return run_command(name, module, args)


def run_command(name: str, module: Any, args: argparse.Namespace) -> int:
    """``module.run(args)`` behind the one error path."""
    previous = None
    try:
        previous = signal.signal(signal.SIGTERM, _raise_interrupted)
    except ValueError:  # not the main thread (a test driving main() from a thread): leave it
        pass
    try:
        return int(module.run(args) or 0)
    except (Exception, KeyboardInterrupt) as error:
        return failure_exit(f"marsnav {name}", error)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def failure_exit(prefix: str, error: Exception | KeyboardInterrupt) -> int:
    """The one error path: ``error`` as one line on stderr (after ``prefix``) and its exit code
    (module docstring). With :data:`DEBUG_ENV` set an unexpected exception is re-raised."""
    if isinstance(error, ConfigError):
        _say(f"{prefix}: configuration error: {error}")
        return USAGE_EXIT
    if isinstance(error, UsageError):
        _say(f"{prefix}: error: {error}")
        return USAGE_EXIT
    if isinstance(error, KeyboardInterrupt):
        signum = getattr(error, "signum", signal.SIGINT)
        hint = getattr(error, "hint", "")
        _say(f"{prefix}: interrupted by {signal.Signals(signum).name}" + (f"; {hint}" if hint else ""))
        return 128 + int(signum)
    missing = optional_extra(error)
    if missing is not None:
        module, extra = missing
        _say(f"{prefix}: needs {module}, which the slim install leaves out; install it with "
             f"pip install 'marsnav[{extra}]'")
        return USAGE_EXIT
    if isinstance(error, (ValueError, OSError)):
        _say(f"{prefix}: error: {error}")
        return FAILURE_EXIT
    if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
        raise error
    _say(f"{prefix}: unexpected {type(error).__name__}: {error} (rerun with {DEBUG_ENV}=1 "
         "for the traceback, and please report it)")
    return FAILURE_EXIT


def _say(message: str) -> None:
    print(one_line(message), file=sys.stderr, flush=True)


if __name__ == "__main__":
    # `python -m marsnav.cli`: this file runs as __main__, a second copy of the module whose
    # UsageError is not the one the subcommands raise; run the imported module's main.
    from marsnav.cli import main as imported_main

    sys.exit(imported_main())
