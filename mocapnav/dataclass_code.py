"""The compiled methods of mocapnav's dataclasses, kept between runs like a module's ``.pyc``.

:mod:`dataclasses` writes the source of each class's ``__init__``, ``__repr__``, ``__eq__``,
``__hash__``, ``__setattr__`` and ``__delattr__`` and compiles it with ``exec`` every time the
class is made: about 0.4 ms of compiling a frozen class, three quarters of what making it
costs. ``check`` makes 72 classes, a simulated flight about 160, so this was most of their
start-up after the interpreter's own (docs/performance.md, "Start-up: the dataclasses' code
kept").

:func:`install` puts a stand-in for ``exec`` into :mod:`dataclasses` that, for a class of a
``mocapnav`` module, looks the source text up in a cache of code objects before compiling it.
The text is the key, so a class whose fields, defaults or options change gets new code; what
runs is the code ``exec(text)`` would have compiled (``compile`` with the same file name, no
inherited ``__future__`` flags, the same optimisation level): the same classes, only made
faster. Every other ``exec`` (other packages' dataclasses, the tests') goes to the builtin.

The cache is a file beside the package's ``.pyc`` files (``importlib.util.cache_from_source``
of this module, suffix ``.code``), marked with the bytecode's magic number, with one
marshalled table per module so that a start-up unmarshals only the modules it imports. It is
written at exit when a run compiled something new, under the rules of ``.pyc`` files: not when
``sys.dont_write_bytecode`` (``PYTHONDONTWRITEBYTECODE``, ``python -B``) is set, silently not
when the directory is not writable, atomically (a temporary file renamed over the old one)
so that parallel runs (``campaign --jobs``) each leave a whole file. A missing, stale or
damaged file is compiled afresh, never an error.
"""

from __future__ import annotations

import builtins
import marshal
import os
import sys
from importlib.util import MAGIC_NUMBER, cache_from_source
from typing import Any

FORMAT = b"mocapnav dataclass code 1\n"
PREFIX = "mocapnav"
KEEP_STALE_MAX = 2
"""A module's table keeps the entries this run did not use (an older version of its classes,
a class made only by other commands) while it holds at most this many times the used ones."""

_exec = builtins.exec
_path: str | None = None
_stored: dict[str, bytes] = {}          # module -> its marshalled table, as read from the file
_tables: dict[str, dict[str, Any]] = {}  # module -> source text -> code, unmarshalled on use
_used: dict[str, set[str]] = {}         # module -> texts this run looked up
_missed: set[str] = set()               # modules for which this run compiled new code
_installed = False


def cache_path() -> str:
    """Where the cache lives (beside this module's ``.pyc``, honouring ``sys.pycache_prefix``)."""
    return os.path.splitext(cache_from_source(__file__))[0] + ".code"


def _load(path: str) -> dict[str, bytes]:
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError:
        return {}
    head = FORMAT + MAGIC_NUMBER
    if not data.startswith(head):
        return {}
    try:
        table = marshal.loads(memoryview(data)[len(head):])   # (a slice of bytes: a copy)
    except (EOFError, ValueError, TypeError):
        return {}
    if not isinstance(table, dict):
        return {}
    return {k: v for k, v in table.items() if isinstance(k, str) and isinstance(v, bytes)}


def _table(module: str) -> dict[str, Any]:
    table = _tables.get(module)
    if table is None:
        table = {}
        raw = _stored.get(module)
        if raw is not None:
            try:
                loaded = marshal.loads(raw)
            except (EOFError, ValueError, TypeError):
                loaded = None
            if isinstance(loaded, dict):
                table = loaded
        _tables[module] = table
    return table


def cached_exec(source: Any, globals: dict | None = None, locals: Any = None, /,
                **kwargs: Any) -> None:
    """``exec``, with the code of a mocapnav class's generated methods taken from the cache."""
    if globals is None:                  # the builtin's meaning: the caller's namespaces
        caller = sys._getframe(1)
        globals = caller.f_globals
        if locals is None:
            locals = caller.f_locals
    module = globals.get("__name__")
    if type(source) is str and type(module) is str and (
            module == PREFIX or module.startswith(PREFIX + ".")):
        table = _table(module)
        code = table.get(source)
        if code is None:
            code = compile(source, "<string>", "exec", dont_inherit=True)
            table[source] = code
            _missed.add(module)
        _used.setdefault(module, set()).add(source)
        source = code
    _exec(source, globals, locals, **kwargs)


def save() -> None:
    """Write the cache if this run compiled anything new (see the module's docstring)."""
    if not _missed or sys.dont_write_bytecode or _path is None:
        return
    out = dict(_load(_path))
    for module in _missed:
        table = _tables[module]
        used = _used.get(module, set())
        if len(table) > KEEP_STALE_MAX * max(len(used), 1):
            table = {k: v for k, v in table.items() if k in used}
        out[module] = marshal.dumps(table)
    tmp = f"{_path}.{os.getpid()}.tmp"
    try:
        os.makedirs(os.path.dirname(_path), exist_ok=True)
        with open(tmp, "wb") as f:
            f.write(FORMAT + MAGIC_NUMBER + marshal.dumps(out))
        os.replace(tmp, _path)
    except OSError:
        try:
            os.unlink(tmp)
        except OSError:
            pass
    _missed.clear()


def install() -> None:
    """Read the cache and route :mod:`dataclasses`' ``exec`` through :func:`cached_exec`."""
    global _installed, _path
    if _installed:
        return
    import atexit
    import dataclasses

    _installed = True
    _path = cache_path()
    _stored.update(_load(_path))
    dataclasses.exec = cached_exec       # a module global shadows the builtin for its functions
    atexit.register(save)
