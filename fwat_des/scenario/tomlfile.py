"""Reading the TOML files a user names (scenarios, studies), never more than a size cap.

A scenario of 10⁵ agents with its initial states and a 6-regular graph written out as edge
lists is ~7 MB; :data:`MAX_FILE_BYTES` leaves nine times that. A larger regular file is
refused before it is read; anything else (a pipe, ``/dev/zero``, a device) is read up to one
byte past the cap, so an endless or huge input is refused after at most that much.
"""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path
from typing import Any

#: largest scenario or study file read
MAX_FILE_BYTES = 64 * 2**20


def read_toml(path: Path, what: str = "scenario") -> dict[str, Any]:
    """The table in TOML file ``path``; a :class:`~fwat_des.scenario.ScenarioError` with
    ``(str(path), message)`` if it is missing, unreadable, too large or not TOML."""
    from ..model.errors import ScenarioError

    def refuse(message: str) -> ScenarioError:
        return ScenarioError([(str(path), message)])

    too_large = f"larger than {MAX_FILE_BYTES // 2**20} MiB (not a {what} file?)"
    try:
        with path.open("rb") as fh:
            info = os.fstat(fh.fileno())
            if stat.S_ISREG(info.st_mode) and info.st_size > MAX_FILE_BYTES:
                raise refuse(too_large)
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise refuse("no such file") from None
    except OSError as exc:
        raise refuse(f"cannot read: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise refuse(too_large)
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        where = f"byte 0x{raw[exc.start]:02x} at offset {exc.start}"
        raise refuse(f"not valid TOML: not UTF-8 text ({where})") from None
    except tomllib.TOMLDecodeError as exc:
        raise refuse(f"not valid TOML: {exc}") from None
    except RecursionError:
        raise refuse("not valid TOML: nested too deeply") from None
