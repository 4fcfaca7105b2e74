"""What interrupted or killed writers leave beside an output directory, and how to leave none.

A run is written into a temporary sibling ``.NAME.XXXXXXXX.tmp`` of its directory ``NAME``,
holding an advisory lock (``fcntl.flock``) on a file inside it while it writes
(:func:`writer_lock`); the final swap renames the old directory to ``.NAME.hhhhhhhh.old`` for
an instant, with SIGINT and SIGTERM held back (:func:`fwat_des.output.interrupts.deferred_signals`).
Any exception removes the temporary directory; only a SIGKILL (or a power cut) leaves either
behind, and the next run into the same parent tidies up (:func:`clean_siblings`): it removes
the temporary directories no live process holds and puts back an ``.old`` directory whose
``NAME`` is missing (else removes it, when it holds only outputs).
"""

from __future__ import annotations

import os
import re
import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .manifest import read_manifest, run_output_names

try:
    import fcntl
except ImportError:  # no advisory locks (Windows): stale temporary directories are left
    # (the optional-module idiom: mypy types the name as the module, never None)
    fcntl = None  # type: ignore[assignment]

#: the lock file inside a run's temporary directory, held while the run writes it
LOCK = ".fwat-des.lock"
#: a temporary directory without a held lock and without the writer's pid in its lock file
#: (an older version's, or one killed in the instant between creating it and locking it) is
#: stale once it has not changed for this long (seconds)
STALE_AFTER_S = 60.0
#: ``.NAME.XXXXXXXX.tmp`` (tempfile.mkdtemp's 8 characters) and ``.NAME.hhhhhhhh.old``
TMP_NAME = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]{8}\.tmp$")
OLD_NAME = re.compile(r"^\.(?P<name>.+)\.[0-9a-f]{8}\.old$")


@contextmanager
def writer_lock(directory: Path) -> Iterator[Path]:
    """Hold an advisory lock on ``directory/LOCK`` while the body writes ``directory``, so
    that :func:`clean_siblings` never removes it; yields the lock file's path (which the
    body may remove before renaming ``directory``: the lock stays held until the end)."""
    path = directory / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                pass  # no locks on this file system: the directory looks "unknown", kept
            else:
                os.write(fd, f"{os.getpid()}\n".encode())  # locked and owned: see _is_stale
        yield path
    finally:
        os.close(fd)


def clean_siblings(out: Path) -> None:
    """Tidy what killed writers left beside ``out``: temporary directories that no live
    process holds are removed; ``.NAME.*.old`` (``NAME`` = ``out``'s name) is put back as
    ``out`` when ``out`` is missing, else removed if it holds only outputs — unless a live
    writer of ``NAME`` may be swapping it. Never raises for what it cannot read or remove."""
    out = Path(os.path.abspath(out))
    try:
        entries = [e for e in os.scandir(out.parent) if e.is_dir(follow_symlinks=False)]
    except OSError:
        return
    busy = False  # a temporary directory of out's name that may be live
    for entry in entries:
        match = TMP_NAME.match(entry.name)
        if match is None:
            continue
        if _is_stale(Path(entry.path)):
            shutil.rmtree(entry.path, ignore_errors=True)
        elif match["name"] == out.name:
            busy = True
    if busy:
        return
    olds = [e for e in entries if (m := OLD_NAME.match(e.name)) and m["name"] == out.name]
    olds.sort(key=lambda e: _mtime(e.path), reverse=True)  # the newest is put back
    for entry in olds:
        try:
            if not os.path.lexists(out):
                os.rename(entry.path, out)
            elif _removable(Path(entry.path)):
                shutil.rmtree(entry.path, ignore_errors=True)
        except OSError:
            continue


def _removable(directory: Path) -> bool:
    """Whether ``directory`` (a run directory put aside by a swap) is empty or holds only a
    run's output: the names a run writes, or those its manifest lists."""
    manifest = read_manifest(directory)
    listed = manifest["files"] if manifest is not None and manifest["verb"] == "run" else []
    return _holds_only(directory, run_output_names() | set(listed))


def _is_stale(tmp: Path) -> bool:
    """Whether a run's temporary directory was left by a writer that is gone."""
    try:
        fd = os.open(tmp / LOCK, os.O_RDWR)
    except FileNotFoundError:  # an older version's, or the instants around the lock's life
        return _old_enough(tmp) and _holds_only(tmp, run_output_names())
    except OSError:
        return False
    try:
        if fcntl is None:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # held (BlockingIOError), or no locks here: either way, keep it
            return False
        return bool(os.read(fd, 64)) or _old_enough(tmp)
    finally:
        os.close(fd)


def _holds_only(directory: Path, names: frozenset[str]) -> bool:
    try:
        return all(
            e.is_file(follow_symlinks=False) and e.name in names for e in os.scandir(directory)
        )
    except OSError:
        return False


def _old_enough(path: Path) -> bool:
    return time.time() - _mtime(path) > STALE_AFTER_S


def _mtime(path: str | Path) -> float:
    try:
        return os.stat(path, follow_symlinks=False).st_mtime
    except OSError:
        return time.time()
