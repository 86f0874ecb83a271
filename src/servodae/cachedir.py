"""The cache directory of servodae: where generated kernels, compiled
loops, lambdified functions and stored derivations live between processes.

:func:`cache_dir` is ``$SERVODAE_CACHE`` or ``~/.cache/servodae`` (a private
temporary directory, with a :class:`CacheWarning`, when that cannot be
written).  Every text entry is *sealed*: its last line holds its file name
and the SHA-256 of that name and the text before it (:func:`sealed`), so
that a truncated, emptied or edited file, or one moved or swapped with
another entry (two kernel modules of one size would give each other's
numbers), is recognized (:func:`damage`) and made again; pickles hold the
same in their first line (:func:`write_pickle`).

The cache is an optimization: when an entry cannot be written (a full disk,
a read-only directory under the cache), :func:`write_entry` moves the cache
to a private temporary directory for the rest of the process, with one
:class:`CacheWarning` that names the directory, the error and the
environment variable to set, and writes the entry there.
"""

from __future__ import annotations

import atexit
import errno
import hashlib
import os
import shutil
import tempfile
import warnings
from pathlib import Path

from .io import TEMP_MARK

__all__ = ["CacheWarning", "cache_dir", "loops_dir", "sealed", "damage", "STALE", "write_entry", "fall_back", "read_pickle", "write_pickle"]


class CacheWarning(RuntimeWarning):
    """The kernel cache was repaired or replaced (the run goes on)."""


#: Configured cache directory (``("loops", path)`` for :func:`loops_dir`) -> the directory used (itself, or a fallback).
_CACHE_DIRS: dict[object, Path] = {}


def cache_dir() -> Path:
    """Where generated kernels live: ``$SERVODAE_CACHE`` or ``~/.cache/servodae``.

    When that directory cannot be created or written, a private temporary
    directory is used for the rest of the process (removed at exit), with a
    :class:`CacheWarning` naming the directory and ``SERVODAE_CACHE``.
    """
    configured = Path(os.environ.get("SERVODAE_CACHE") or Path.home() / ".cache" / "servodae")
    if configured not in _CACHE_DIRS:
        problem = _unwritable(configured)
        if problem is None:
            _CACHE_DIRS[configured] = configured
        else:
            fallback = Path(tempfile.mkdtemp(prefix="servodae-cache-"))
            atexit.register(shutil.rmtree, fallback, True)
            warnings.warn(
                f"kernel cache {configured} {problem}; using {fallback} for this run (compiled again each run): "
                "set SERVODAE_CACHE to a writable directory",
                CacheWarning,
                stacklevel=2,
            )
            _CACHE_DIRS[configured] = fallback
    return _CACHE_DIRS[configured]


def loops_dir() -> Path:
    """Where the compiled time loops (``runtime_<sha>.so``,
    :mod:`servodae.codegen.runtime`) are built: once per machine, whatever
    ``SERVODAE_CACHE`` says.

    ``$SERVODAE_LOOPS_CACHE``, or ``~/.cache/servodae/loops``.  The loops do
    not depend on any model, so a new kernel cache (a new project, a test's
    temporary cache) finds them compiled; a model's kernels alone are
    compiled for it.  When that directory cannot be written, the loops go
    into :func:`cache_dir`.
    """
    configured = os.environ.get("SERVODAE_LOOPS_CACHE")
    wanted = Path(configured) if configured else Path.home() / ".cache" / "servodae" / "loops"
    key = ("loops", wanted)
    if key not in _CACHE_DIRS:
        _CACHE_DIRS[key] = wanted if _unwritable(wanted) is None else cache_dir()
    return _CACHE_DIRS[key]


def _unwritable(d: Path) -> str | None:
    """Why files cannot be created in ``d``, or ``None``."""
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        return f"cannot be created ({e.strerror})"
    try:
        # named like servodae's temporaries, so that a killed probe is swept up
        fd, name = tempfile.mkstemp(dir=d, prefix=f".probe{TEMP_MARK}{os.getpid()}-", suffix=".tmp")
    except OSError as e:
        return f"is not writable ({e.strerror})"
    os.close(fd)
    os.unlink(name)
    return None


#: The last line of a sealed text entry: its file name, then the SHA-256 of
#: that name and the text above it (the name: a swapped entry is damaged).
_SEAL = "# end of servodae cache entry "
#: The end line of servodae 1.x entries (content only): made again, without a warning.
_OLD_SEAL = b"# end of servodae kernel module, sha256 "
#: What :func:`damage` says of an entry sealed by an earlier servodae (not a damage: made again quietly).
STALE = "sealed by an earlier servodae"


def _digest(name: str, data: bytes) -> str:
    return hashlib.sha256(name.encode() + b"\n" + data).hexdigest()


def sealed(text: str, name: str) -> str:
    """``text`` with the end line that seals it as the entry ``name`` (its file name)."""
    return f"{text}{_SEAL}{name}, sha256 {_digest(name, text.encode())}\n"


def damage(path: Path) -> str | None:
    """What is wrong with the cached text entry ``path``, or ``None``;
    :data:`STALE` for an entry of an earlier servodae."""
    try:
        data = path.read_bytes()
    except OSError as e:
        return f"unreadable: {e.strerror}"
    i = data.rfind(_SEAL.encode())
    if i < 0:
        if _OLD_SEAL in data:
            return STALE
        return "empty" if not data.strip() else "truncated: no end line"
    name, _, digest = data[i + len(_SEAL) :].decode(errors="replace").strip().rpartition(", sha256 ")
    if name != path.name:
        return f"it is sealed as {name!r}: moved or swapped with another entry"
    if digest != _digest(name, data[:i]):
        return "its content does not match its SHA-256"
    return None


# -- a cache that cannot be written ----------------------------------------------------------
#: The private directory that replaces unwritable cache directories (one per process).
_FALLBACK: list[Path] = []
#: The directories it replaces (warned once each: a path taken before the warning comes back).
_MOVED: set[Path] = set()


def _fallback_dir() -> Path:
    if not _FALLBACK:
        d = Path(tempfile.mkdtemp(prefix="servodae-cache-"))
        atexit.register(shutil.rmtree, d, True)
        _FALLBACK.append(d)
    return _FALLBACK[0]


def fall_back(d: Path, error: OSError, stacklevel: int = 3) -> Path:
    """Replace the cache directory ``d``, where an entry could not be
    written (``error``), by a private temporary directory for the rest of
    the process, with one :class:`CacheWarning`; the directory to write in.

    Raises
    ------
    OSError
        If ``d`` is that temporary directory already (it cannot be written
        either), naming it and the remedy.
    """
    d = Path(d)
    if _FALLBACK and d == _FALLBACK[0]:
        raise OSError(error.errno, f"the temporary kernel cache {d} cannot be written either ({error.strerror}); "
                      "free space there, or set SERVODAE_CACHE and TMPDIR to a writable directory")
    new = _fallback_dir()
    if d in _MOVED:
        return new
    _MOVED.add(d)
    moved = [k for k, v in _CACHE_DIRS.items() if v == d]
    variable = "SERVODAE_LOOPS_CACHE" if moved and all(isinstance(k, tuple) for k in moved) else "SERVODAE_CACHE"
    for k in moved:
        _CACHE_DIRS[k] = new
    if not moved:  # a directory not reached through cache_dir(): it says its own once
        _CACHE_DIRS[("unwritable", d)] = new
    what = "is full" if error.errno in (errno.ENOSPC, errno.EDQUOT) else "cannot be written"
    why = f"{error.strerror or error}" + (f": {Path(error.filename).name}" if error.filename else "")
    warnings.warn(
        f"kernel cache {d} {what} ({why}); using {new} for the rest of this run (compiled again each run): "
        f"free space there or set {variable} to a writable directory",
        CacheWarning,
        stacklevel=stacklevel,
    )
    return new


def write_entry(path: Path, write) -> Path:
    """``write(path)``, the writer of a cache entry; when it raises
    ``OSError`` (a full disk, a read-only directory), the entry is written
    by ``write`` into the directory :func:`fall_back` gives instead.
    Returns the path written."""
    path = Path(path)
    try:
        write(path)
        return path
    except OSError as e:
        new = fall_back(path.parent, e, stacklevel=4) / path.name
        write(new)
        return new


#: First line of a cached pickle: ``servodae pickle 2 <file name> sha256 <SHA-256 of the name and the pickle>``.
_PICKLE_SEAL = b"servodae pickle 2 "
_OLD_PICKLE_SEAL = b"servodae pickle sha256 "


def write_pickle(path: Path, value) -> Path:
    """``value`` pickled into ``path`` (atomically, :func:`write_entry`:
    into a temporary cache when ``path`` cannot be written), after a first
    line with the file name and the SHA-256 of name and pickle; the path
    written.  Raises ``OSError`` or ``pickle``'s errors."""
    import pickle

    from .io import write_bytes

    body = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)

    def write(p: Path) -> None:
        write_bytes(p, _PICKLE_SEAL + f"{p.name} sha256 {_digest(p.name, body)}".encode() + b"\n" + body)

    return write_entry(path, write)


def read_pickle(path: Path) -> tuple[object, str | None]:
    """What :func:`write_pickle` wrote to ``path``: ``(value, None)``, or
    ``(None, why)`` when the file is missing (``why == "missing"``; also
    for a pickle of an earlier servodae) or damaged (truncated, edited,
    moved or swapped with another entry, not a pickle of this version)."""
    import pickle

    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None, "missing"
    except OSError as e:
        return None, f"unreadable: {e.strerror}"
    head, _, body = data.partition(b"\n")
    if head.startswith(_OLD_PICKLE_SEAL):
        return None, "missing"
    name, _, digest = head[len(_PICKLE_SEAL) :].decode(errors="replace").rpartition(" sha256 ")
    if not head.startswith(_PICKLE_SEAL) or digest != _digest(name, body):
        return None, "its content does not match its SHA-256"
    if name != path.name:
        return None, f"it is sealed as {name!r}: moved or swapped with another entry"
    try:
        return pickle.loads(body), None
    except Exception as e:  # whatever a pickle of another version raises
        return None, f"{type(e).__name__}: {e}"
