"""What the command line's verbs share: exit codes, ``BadInput``, printing, sweep outputs."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: exit codes (contract): 0 done (a diverged run is a result), 2 bad input, 1 anything else;
#: an interrupt exits 128 + its signal (fwat_des.output.interrupts.exit_code)
EXIT_OK, EXIT_ERROR, EXIT_BAD_INPUT = 0, 1, 2
#: the reader of stdout went away (`fwat-des schema | head`): 128 + SIGPIPE, as a shell says
EXIT_BROKEN_PIPE = 141


class StdoutClosed(Exception):
    """The reader of stdout went away (``fwat-des schema | head``) while a verb printed to it.

    Raised by :func:`_out` only: a BrokenPipeError from anything else (a pipe of the sweep's
    process pool, of the figures' helper) is an error like any other, and is reported as one."""


class BadInput(Exception):
    """Bad input found by the CLI itself; ``errors`` as ``(path, message)`` like ScenarioError."""

    def __init__(self, errors: list[tuple[str, str]]):
        self.errors = list(errors)
        super().__init__("; ".join(f"{p}: {m}" for p, m in errors))


def plugin_option(parser: Any) -> None:
    """``--plugin MODULE``, repeatable: what it imports registers laws and models."""
    parser.add_argument(
        "--plugin",
        dest="plugins",
        action="append",
        default=[],
        metavar="MODULE",
        help="import a module (by name, or a .py file) that registers laws or network models "
        "before reading the scenario; repeatable. Installed packages' entry points need none",
    )


def load_plugins(specs: list[str]) -> None:
    """Import each ``--plugin``; BadInput naming every one that fails."""
    if not specs:
        return
    from ..model.plugins import PluginError, load_plugin

    errors = []
    for spec in specs:
        try:
            load_plugin(spec)
        except PluginError as exc:
            errors.append(("--plugin", str(exc)))
    if errors:
        raise BadInput(errors)


def write_sweep_outputs(
    directory: Path, runs: Any, formats: Sequence[str] = ("png",)
) -> list[Path]:
    from ..studies.store import read_meta
    from ..studies.summary import write_sweep_outputs

    return write_sweep_outputs(directory, runs, read_meta(directory), formats)


def format_option(parser: Any, what: str) -> None:
    """``--format png|pdf|svg``: the file formats of the figures, a comma-separated list."""
    parser.add_argument(
        "--format",
        dest="formats",
        default="png",
        metavar="FMT[,FMT]",
        help=f"write {what} as png, pdf or svg, or several: --format png,pdf (default png)",
    )


def formats_of(args: Any, errors: list[tuple[str, str]]) -> tuple[str, ...]:
    """The figure formats ``--format`` names; a bad value is appended to ``errors``."""
    from ..output.manifest import FIGURE_FORMATS, parse_formats

    try:
        return parse_formats(args.formats)
    except ValueError as exc:
        errors.append(("--format", str(exc)))
        return FIGURE_FORMATS[:1]


def _describe(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _write(stream: Any, text: str) -> None:
    try:
        print(text, file=stream)
    except UnicodeEncodeError:  # a terminal or pipe that cannot show λ, η, ≥, ...
        enc = getattr(stream, "encoding", None) or "ascii"
        print(text.encode(enc, "backslashreplace").decode(enc), file=stream)


def _out(text: str) -> None:
    try:
        _write(sys.stdout, text)
    except BrokenPipeError:
        raise StdoutClosed from None


def _err(text: str) -> None:
    _write(sys.stderr, text)
