"""What the command line's verbs share: exit codes, ``BadInput``, printing, sweep outputs."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

#: exit codes (contract): 0 done (a diverged run is a result), 2 bad input, 1 anything else;
#: an interrupt exits 128 + its signal (fwat_des.output.interrupts.exit_code)
EXIT_OK, EXIT_ERROR, EXIT_BAD_INPUT = 0, 1, 2
#: the reader of stdout went away (`fwat-des schema | head`): 128 + SIGPIPE, as a shell says
EXIT_BROKEN_PIPE = 141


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


def write_sweep_outputs(directory: Path, runs: Any) -> list[Path]:
    from ..studies.store import read_meta
    from ..studies.summary import write_sweep_outputs

    return write_sweep_outputs(directory, runs, read_meta(directory))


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
    _write(sys.stdout, text)


def _err(text: str) -> None:
    _write(sys.stderr, text)
