"""The cache directory of servodae: where generated kernels, compiled
loops, lambdified functions and stored derivations live between processes.

:func:`cache_dir` is ``$SERVODAE_CACHE`` or ``~/.cache/servodae`` (a private
temporary directory, with a :class:`CacheWarning`, when that cannot be
written).  Every text entry is *sealed*: its last line holds the SHA-256 of
the text before it (:func:`sealed`), so that a truncated, emptied or edited
file is recognized (:func:`damage`) and made again.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import tempfile
import warnings
from pathlib import Path

from .io import TEMP_MARK

__all__ = ["CacheWarning", "cache_dir", "loops_dir", "sealed", "damage", "read_pickle", "write_pickle"]


class CacheWarning(RuntimeWarning):
    """The kernel cache was repaired or replaced (the run goes on)."""


#: Configured cache directory -> the directory used (itself, or a fallback).
_CACHE_DIRS: dict[Path, Path] = {}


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
    """Where the shared time loops (:mod:`servodae.codegen.loops`) are
    compiled: once per machine, whatever ``SERVODAE_CACHE`` says.

    ``$SERVODAE_LOOPS_CACHE``, or ``~/.cache/servodae/loops``.  The loops do
    not depend on any model, so a new kernel cache (a new project, a test's
    temporary cache) finds them compiled; a model's kernels alone are compiled
    for it (about 1.3 s a loop saved, ``bench/README.md``).  When that
    directory cannot be written, the loops go into :func:`cache_dir`.
    """
    configured = os.environ.get("SERVODAE_LOOPS_CACHE")
    wanted = Path(configured) if configured else Path.home() / ".cache" / "servodae" / "loops"
    key = Path("<loops>") / wanted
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


#: The last line of a generated module, before the SHA-256 of the text above it.
_SEAL = "# end of servodae kernel module, sha256 "


def sealed(text: str) -> str:
    return f"{text}{_SEAL}{hashlib.sha256(text.encode()).hexdigest()}\n"


def damage(path: Path) -> str | None:
    """What is wrong with the cached module ``path``, or ``None``."""
    try:
        data = path.read_bytes()
    except OSError as e:
        return f"unreadable: {e.strerror}"
    i = data.rfind(_SEAL.encode())
    if i < 0:
        return "empty" if not data.strip() else "truncated: no end line"
    if data[i + len(_SEAL):].strip().decode(errors="replace") != hashlib.sha256(data[:i]).hexdigest():
        return "its content does not match its SHA-256"
    return None


#: First line of a cached pickle, before the SHA-256 of the pickle after it.
_PICKLE_SEAL = b"servodae pickle sha256 "


def write_pickle(path: Path, value) -> None:
    """``value`` pickled into ``path`` (atomically), after a first line with
    the SHA-256 of the pickle.  Raises ``OSError`` or ``pickle``'s errors."""
    import pickle

    from .io import write_bytes

    body = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    write_bytes(path, _PICKLE_SEAL + hashlib.sha256(body).hexdigest().encode() + b"\n" + body)


def read_pickle(path: Path) -> tuple[object, str | None]:
    """What :func:`write_pickle` wrote to ``path``: ``(value, None)``, or
    ``(None, why)`` when the file is missing (``why == "missing"``) or
    damaged (truncated, edited, not a pickle of this version)."""
    import pickle

    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None, "missing"
    except OSError as e:
        return None, f"unreadable: {e.strerror}"
    head, _, body = data.partition(b"\n")
    if not head.startswith(_PICKLE_SEAL) or head[len(_PICKLE_SEAL) :].decode(errors="replace") != hashlib.sha256(body).hexdigest():
        return None, "its content does not match its SHA-256"
    try:
        return pickle.loads(body), None
    except Exception as e:  # whatever a pickle of another version raises
        return None, f"{type(e).__name__}: {e}"
