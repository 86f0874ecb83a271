"""The compiled loops in C (``runtime.c``), for kernels in C.

:func:`runtime` builds ``runtime.c`` once per machine into
``runtime_<sha>.so`` in :func:`~servodae.cachedir.loops_dir` (its SHA-256
beside it, checked on every load, like a kernel library) and loads it with
``ctypes``; the kernel modules bind them to their kernels'
addresses (:func:`servodae.codegen.loader._attach_loops`), with the same
arguments as their Numba twins in :mod:`.loops`.

Which loops a module gets (measured, ``bench/README.md``): with the kernels
in C, these; with the Numba kernels (no compiler, a failed build,
``SERVODAE_KERNELS=numba``), the Numba loops of :mod:`.loops`.  Both give
the same results bit for bit (``tests/test_runtime.py``); the step costs
the same within a few per cent; the C loops cost a ``dlopen`` where Numba's
import and first cached load took 0.45-0.75 s, which was most of a cached
``servodae solve``.  ``SERVODAE_LOOPS=numba`` keeps the Numba loops with
the C kernels (for comparison).

The status codes the loops write are generated from
:class:`servodae.errors.Status` (:func:`status_defines`), so the library's
name, the SHA-256 of what is compiled, changes with them.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import threading
from pathlib import Path

import numpy as np

from ..cachedir import loops_dir
from ..errors import Status
from .cbuild import c_compiler, load_library

__all__ = ["runtime", "RUNTIME_ERROR", "source", "status_defines", "loops_source"]

_SOURCE = Path(__file__).with_name("runtime.c")
_VERSION = 1
_LOCK = threading.Lock()
_LOADED: dict[Path, object] = {}
#: Why the C loops could not be built or loaded (``None``: they were, or were not asked for).
RUNTIME_ERROR: str | None = None

_P, _I, _D = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double
_ARGTYPES = {
    "bdf_run": [_P, _P, _P, _I, _I, _P, _I, _D, _P, _I, _I, _P, _I, _P, _D, _I, _P, _I, _P, _P, _P],
    "radau_run": [_P, _P, _P, _I, _I, _D, _P, _I, _P, _I, _P, _P, _P, _D, _I, _P, _I, _P, _P, _P],
    "pointwise_run": [_P, _P, _I, _I, _P, _I, _P, _P, _I],
    "block_run": [_P, _P, _I, _I, _I, _P, _P, _P, _P, _P, _I, _P, _P, _I, _D, _I, _P, _I, _P, _P, _P],
    "pp_jets": [_P, _I, _P, _I, _I, _P, _I, _I, _I, _P, _I],
}


def status_defines() -> str:
    """One ``#define STATUS_<NAME> <code>`` line per member of
    :class:`~servodae.errors.Status`, for ``runtime.c``.

    Examples
    --------
    >>> print(status_defines().splitlines()[1])
    #define STATUS_NEWTON_FAILED 1
    """
    return "".join(f"#define STATUS_{s.name} {int(s)}\n" for s in Status)


def source() -> str:
    """The C source that is compiled: the status codes, then ``runtime.c``."""
    return "/* generated from servodae.errors.Status */\n" + status_defines() + _SOURCE.read_text()


def loops_source() -> str:
    """The source of the Numba loops' sealed copy: ``loops.py`` and, as its
    last line, the status codes it reads from :class:`~servodae.errors.Status`,
    so that the copy's name (its SHA-256) and Numba's cache change with them
    (Numba keeps a module constant as it was compiled)."""
    codes = " ".join(f"{s.name}={int(s)}" for s in Status)
    return Path(__file__).with_name("loops.py").read_text() + f"\n# status codes (servodae.errors.Status): {codes}\n"


def wanted() -> bool:
    """Whether the C loops are to be used: a C compiler, and neither
    ``SERVODAE_KERNELS=numba`` nor ``SERVODAE_LOOPS=numba``."""
    return os.environ.get("SERVODAE_LOOPS", "").strip().lower() != "numba" and c_compiler() is not None


#: The folder of the loops for the last settings seen (see :func:`runtime`).
_LAST: dict = {}


def runtime():
    """The loaded C loops (a ``ctypes.CDLL`` with typed functions), or
    ``None`` when they are not wanted or cannot be built (then
    :data:`RUNTIME_ERROR` says why, and the Numba loops are used)."""
    global RUNTIME_ERROR
    # every compiled loop asks for this: looking up the compiler and the cache
    # folder each time cost about 1 ms a call, once the settings are the same
    key = tuple(os.environ.get(v) for v in ("SERVODAE_LOOPS", "SERVODAE_KERNELS", "CC", "PATH", "SERVODAE_LOOPS_CACHE", "HOME"))
    hit = _LAST.get(key)
    if hit is not None:
        return _LOADED.get(hit[0]) if hit[0] is not None else None
    if not wanted():
        _LAST.clear()
        _LAST[key] = (None,)
        return None
    d = loops_dir()
    with _LOCK:
        if d not in _LOADED:
            src = source()
            tag = hashlib.sha256(src.encode()).hexdigest()[:16]
            lib, error = load_library(src, d / f"runtime_{tag}.so", "compiled loops", stacklevel=5)
            if lib is not None:
                lib.servodae_runtime_version.restype = _I
                if lib.servodae_runtime_version() != _VERSION:
                    lib, error = None, f"runtime_{tag}.so has ABI version {lib.servodae_runtime_version()}, not {_VERSION}"
            if lib is not None:
                for name, args in _ARGTYPES.items():
                    fn = getattr(lib, name)
                    fn.argtypes, fn.restype = args, _I
            RUNTIME_ERROR = error
            _LOADED[d] = lib
        _LAST.clear()
        _LAST[key] = (d,)
        return _LOADED[d]


def ptr(a: np.ndarray) -> int:
    """The data pointer of a C-contiguous array (the caller keeps it alive)."""
    return a.ctypes.data


def check(rc: int, what: str) -> None:
    if rc != 0:
        raise MemoryError(f"{what}: the compiled loop could not allocate its work arrays")


def pp_jets(lib, breaks, packed, t, order: int, dim: int, out) -> None:
    """``out[n]`` (zero on entry): the jets of the piecewise polynomial at
    ``t[n]`` (:meth:`servodae.trajectories.PiecewisePolynomial.jets`)."""
    check(
        lib.pp_jets(ptr(breaks), breaks.size, ptr(packed), packed.shape[1] - 1, packed.shape[2], ptr(t), t.size, order, dim, ptr(out), out.shape[1]),
        "polynomial jets",
    )
