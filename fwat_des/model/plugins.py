"""Registries of what a user may add — laws, delay and loss models, sweep measures — and how
another process (a sweep's worker) comes to hold the same registrations.

A :class:`Registry` maps names to items (classes or functions). The shipped items are
registered exactly as a user's are. Three ways in:

* ``register`` (``fwat_des.register_law`` and its siblings), from the user's own code;
* :func:`load_plugin` (``fwat-des --plugin MODULE``, or ``plugins = [...]`` in a scenario or
  study): imports a module, or a ``.py`` file, whose import registers things;
* entry points of installed packages, in the groups ``fwat_des.laws``, ``fwat_des.delays``,
  ``fwat_des.losses`` and ``fwat_des.measures``: loaded the first time a registry is asked for
  a name it does not hold, or for all its names. An entry point names an item (registered
  under the entry point's name) or a module (whose import registers).

:func:`state` is what a worker needs to see the same registrations: the plug-ins loaded by
:func:`load_plugin` (to import again) and the items registered from the user's own code (sent
along: a class of an importable module pickles by reference, one of ``__main__`` by value
where the executor can, as Dask's cloudpickle does). :func:`restore` applies it.

Imports: nothing of fwat_des.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import sys
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Generic, TypeVar

T = TypeVar("T")

#: entry-point group of each registry
GROUPS = {
    "law": "fwat_des.laws",
    "delay": "fwat_des.delays",
    "loss": "fwat_des.losses",
    "measure": "fwat_des.measures",
}


class PluginError(ValueError):
    """A plug-in that cannot be loaded or registered; the message says which and why."""


class Registry(Generic[T]):
    """Names → items of one kind (``"law"``, ``"delay"``, ``"loss"``, ``"measure"``).

    ``check(name, item)`` (given by the kind's module) raises :class:`PluginError` for an item
    that does not fulfil the kind's contract, before it is registered.
    """

    def __init__(self, kind: str, check: Callable[[str, Any], None] | None = None):
        self.kind = kind
        self.group = GROUPS[kind]
        self._check = check
        self._items: dict[str, T] = {}
        self._shipped: set[str] = set()
        self._user: dict[str, T] = {}  # registered by a user's code (what state() sends)
        self._entry_points_loaded = False
        self._broken: dict[str, str] = {}  # entry points that failed to load: why
        REGISTRIES[kind] = self

    # -- registering ------------------------------------------------------------------------

    def ship(self, name: str, item: T) -> T:
        """Register one of fwat_des's own items (the same checks as a user's)."""
        self._add(name, item, replace=False)
        self._shipped.add(name)
        return item

    def register(self, name: str, item: T, *, replace: bool = False) -> T:
        """Register ``item`` under ``name``. Registering the same item again is a no-op (a
        module imported twice); another item under a taken name needs ``replace=True``, and a
        shipped one cannot be replaced."""
        if self._items.get(name) is item:
            return item
        self._add(name, item, replace=replace)
        self._user[name] = item
        return item

    def _add(self, name: str, item: T, *, replace: bool) -> None:
        if not isinstance(name, str) or not name or name != name.strip():
            raise PluginError(f"a {self.kind} name must be a non-empty string, got {name!r}")
        if name in self._shipped:
            raise PluginError(f"{self.kind} {name!r} is one of fwat_des's own; choose another name")
        if name in self._items and not replace:
            raise PluginError(
                f"{self.kind} {name!r} is already registered (by {_origin(self._items[name])}); "
                "pass replace=True to replace it"
            )
        if self._check is not None:
            self._check(name, item)
        self._items[name] = item

    def unregister(self, name: str) -> None:
        """Remove a user's registration (tests and notebooks); shipped items stay."""
        if name in self._shipped:
            raise PluginError(f"{self.kind} {name!r} is one of fwat_des's own")
        self._items.pop(name, None)
        self._user.pop(name, None)

    # -- looking up -------------------------------------------------------------------------

    def get(self, name: str) -> T | None:
        """The item registered as ``name`` (entry points loaded if needed), or None."""
        if name not in self._items and not self._entry_points_loaded:
            self.load_entry_points()
        if name in self._broken:
            raise PluginError(self._broken[name])
        return self._items.get(name)

    def __getitem__(self, name: str) -> T:
        item = self.get(name)
        if item is None:
            raise KeyError(name)
        return item

    def __contains__(self, name: object) -> bool:
        """Whether ``name`` is registered (an entry point that fails to load is not)."""
        if not isinstance(name, str):
            return False
        try:
            return self.get(name) is not None
        except PluginError:
            return False

    def names(self) -> tuple[str, ...]:
        """Every registered name, shipped first, in registration order."""
        if not self._entry_points_loaded:
            self.load_entry_points()
        return tuple(self._items)

    def items(self) -> Iterator[tuple[str, T]]:
        names = self.names()
        return iter([(n, self._items[n]) for n in names])

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())

    def shipped(self, name: str) -> bool:
        return name in self._shipped

    def shipped_names(self) -> tuple[str, ...]:
        """The shipped names, in registration order (no entry point is loaded)."""
        return tuple(n for n in self._items if n in self._shipped)

    def user_items(self) -> dict[str, T]:
        return dict(self._user)

    def load_entry_points(self) -> None:
        """Load every entry point of this registry's group (once per process)."""
        self._entry_points_loaded = True
        from importlib.metadata import entry_points

        for ep in entry_points(group=self.group):
            if ep.name in self._items:
                continue
            try:
                obj = ep.load()
                if not isinstance(obj, type(sys)):  # (a module: its import registered)
                    self.register(ep.name, obj)
            except Exception as exc:  # one broken package must not hide the others
                self._broken[ep.name] = (
                    f"entry point {ep.name!r} = {ep.value!r} of group {self.group}: "
                    f"{type(exc).__name__}: {exc}"
                )


#: kind → its registry (filled as the registries are made: laws, links, measures)
REGISTRIES: dict[str, Registry[Any]] = {}


def _origin(item: Any) -> str:
    module = getattr(item, "__module__", None)
    return f"module {module}" if module else "fwat_des"


# ------------------------------------------------------------------------------------------
# plug-in modules

#: what load_plugin imported, in order: ("module", name, directory or "") or ("path", file)
_LOADED: list[tuple[str, str, str]] = []


def load_plugin(spec: str, base: str | Path | None = None) -> None:
    """Import a plug-in: a module name (looked up on ``sys.path``, then in ``base`` and the
    current directory) or a path to a ``.py`` file (relative to ``base``, else to the current
    directory). Importing it registers what it holds. Loading the same plug-in twice is a
    no-op.

    Raises
    ------
    PluginError
        If it cannot be found or its import fails.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise PluginError(f"a plug-in must be a module name or a .py file, got {spec!r}")
    spec = spec.strip()
    if _is_file(spec):
        _import_path(Path(resolve_spec(spec, base)), spec)
        return
    directory = ""
    if importlib.util.find_spec(spec.split(".")[0]) is None:
        for where in (base, Path.cwd()):
            if where is not None and importlib.machinery.PathFinder.find_spec(
                spec.split(".")[0], [str(where)]
            ):
                directory = str(Path(where).resolve())
                break
        else:
            raise PluginError(f"plug-in {spec!r}: no module of that name")
    _import_module(spec, directory)


def _is_file(spec: str) -> bool:
    return spec.endswith(".py") or "/" in spec or "\\" in spec


def resolve_spec(spec: str, base: str | Path | None = None) -> str:
    """A plug-in as it is loaded again from anywhere: a file as its absolute path (relative
    to ``base``, else to the current directory), a module name as it is."""
    spec = spec.strip()
    if not _is_file(spec):
        return spec
    path = Path(spec).expanduser()
    if not path.is_absolute():
        path = Path(base or ".") / path
    return str(path.resolve())


def _import_module(name: str, directory: str) -> None:
    entry = ("module", name, directory)
    if entry in _LOADED and name in sys.modules:
        return
    added = bool(directory) and directory not in sys.path
    if added:
        sys.path.insert(0, directory)
    try:
        importlib.import_module(name)
    except PluginError:
        raise
    except Exception as exc:
        raise PluginError(f"plug-in {name!r}: {type(exc).__name__}: {exc}") from None
    finally:
        if added:
            sys.path.remove(directory)
    if entry not in _LOADED:
        _LOADED.append(entry)


def _import_path(path: Path, shown: str) -> None:
    entry = ("path", str(path), "")
    if entry in _LOADED:
        return
    if not path.is_file():
        raise PluginError(f"plug-in {shown!r}: no such file ({path})")
    name = f"fwat_des_plugin_{path.stem}_{abs(hash(str(path))):x}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PluginError(f"plug-in {shown!r}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except PluginError:
        del sys.modules[name]
        raise
    except Exception as exc:
        del sys.modules[name]
        raise PluginError(f"plug-in {shown!r}: {type(exc).__name__}: {exc}") from None
    _LOADED.append(entry)


def load_plugins(specs: Any, base: str | Path | None = None) -> None:
    for spec in specs or ():
        load_plugin(spec, base)


# ------------------------------------------------------------------------------------------
# another process


def user_code() -> bool:
    """Whether this process loaded a plug-in or holds an item registered by a user's code
    (what another interpreter would not know of without :func:`state`)."""
    return bool(_LOADED) or any(r.user_items() for r in REGISTRIES.values())


def state(*, main_by_value: bool = False) -> dict[str, Any]:
    """What a worker needs to hold this process's registrations (picklable).

    The plug-ins :func:`load_plugin` imported are imported again; items registered from an
    importable module are sent by reference. Items of ``__main__``: with ``main_by_value``
    (an executor that pickles by value, like Dask's cloudpickle, or one in this process)
    they are sent along; otherwise the worker imports the main script again, as
    ``__mp_main__`` (as multiprocessing's spawn does), which registers them anew.
    """
    loaded = {
        module.__name__
        for kind, path, _ in _LOADED
        for module in list(sys.modules.values())
        if kind == "path" and getattr(module, "__file__", None) == path
    }
    items: dict[str, dict[str, Any]] = {}
    main_path = None
    for kind, registry in REGISTRIES.items():
        for name, item in registry.user_items().items():
            module = getattr(item, "plugin_module", None) or getattr(item, "__module__", None)
            if module in loaded:
                continue
            if module in ("__main__", "__mp_main__") and not main_by_value:
                main_path = getattr(sys.modules.get("__main__"), "__file__", None)
                continue
            items.setdefault(kind, {})[name] = item
    return {"plugins": list(_LOADED), "main": main_path, "items": items}


def restore(saved: Mapping[str, Any] | None) -> None:
    """Apply :func:`state` from another process: import its plug-ins (and its main script),
    register its items."""
    if not saved:
        return
    main_path = saved.get("main")
    if main_path and getattr(sys.modules.get("__mp_main__"), "__file__", None) != main_path:
        from multiprocessing.spawn import import_main_path

        try:
            import_main_path(main_path)
        except Exception as exc:
            raise PluginError(
                f"the main script {main_path} (where laws or models were registered): "
                f"{type(exc).__name__}: {exc}"
            ) from None
    for kind, first, second in saved.get("plugins", ()):
        if kind == "path":
            _import_path(Path(first), first)
        else:
            _import_module(first, second)
    for kind, own in saved.get("items", {}).items():
        registry = REGISTRIES[kind]
        for name, item in own.items():
            if registry._items.get(name) is not item:
                registry.register(name, item, replace=True)


def pool_state() -> dict[str, Any]:
    """:func:`state` for a process pool's workers (which import by reference): PluginError
    for registrations they cannot import, those made in an interactive session."""
    stranded = interactive_items()
    if stranded:
        raise PluginError(
            f"{', '.join(stranded)} defined in an interactive session: the sweep's worker "
            "processes cannot import it; define it in a module (a .py file) and register it "
            "there, or pass executor= one that runs in this process "
            "(concurrent.futures.ThreadPoolExecutor) or pickles by value (a Dask client)"
        )
    return state()


def interactive_items() -> list[str]:
    """The user's registrations defined in an interactive ``__main__`` (a notebook, a REPL):
    a process pool's workers cannot import them."""
    main = sys.modules.get("__main__")
    if main is not None and getattr(main, "__file__", None):
        return []
    return [
        f"{kind} {name!r}"
        for kind, registry in REGISTRIES.items()
        for name, item in registry.user_items().items()
        if (getattr(item, "plugin_module", None) or getattr(item, "__module__", None)) == "__main__"
    ]
