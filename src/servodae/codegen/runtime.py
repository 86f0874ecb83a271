"""The compiled time loops: ``runtime.c``, the one loop runtime.

:func:`runtime` builds ``runtime.c`` once per machine into
``runtime_<sha>.so`` in :func:`~servodae.cachedir.loops_dir` (its SHA-256
beside it, checked on every load, like a kernel library) and loads it with
``ctypes``; the kernel modules bind its loops to their kernels' addresses
(:func:`servodae.codegen.loader._attach_loops`): the C kernels' or the
Numba kernels' C-callable wrappers, so one backward Euler/BDF, one Radau
IIA, one block solve and one Newton iteration serve both kernel backends.
Without a C compiler the first solve stops with :class:`.cbuild.CompilerError`,
which names the fix (install gcc, or set ``CC``).

Why C and not the Numba twin it replaced (``codegen/loops.py``, removed in
issue 21, item 3), measured on 2 cores shared with other work (load 4-5,
so the spread is wide; ``python bench/loops.py``):

* per step the two cost the same.  The planar crane at dt = 0.01 s:
  backward Euler 0.196-0.209 ms in C against 0.195-0.204 ms in Numba, BDF3
  0.29 against 0.27-0.29 ms, Radau IIA 2.1-2.2 against 2.3 ms.
  ``bench/loops.py`` before the removal, ns a step in C / in Numba (two
  runs): rotary backward Euler dt = 1e-4 887-1265 / 928-1949, planar BDF3
  dt = 1e-4 551-1172 / 1104-1655, chain be-minimal dt = 1e-3 1518-1579 /
  1021-1660, rotary flat block solve dt = 1e-4 835-1706 / 979-1424;
* the Numba loops cost 30-50 ms more on the first call of a process, plus
  Numba's import: a whole cached ``servodae solve planar --dt 0.01`` took
  3.2-4.1 s with the C loops and 4.3-5.7 s with the Numba loops (here,
  again: 0.74-2.1 s against 2.2-3.3 s); a fresh process to its first loop
  call, everything cached, 1.6-2.0 s in C (Numba never imported) against
  2.7-2.9 s with the Numba loops;
* two implementations of each loop had to be kept equal statement for
  statement (``tests/test_runtime.py`` compared them); one cannot drift,
  and the Numba kernels now run on the same loops
  (:mod:`.loader`: the numbers are the same bit for bit, C or Numba
  kernels, on every catalogue model).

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
from .cbuild import CompilerError, c_compiler, load_library, no_compiler

__all__ = ["runtime", "loops", "CompilerError", "RUNTIME_ERROR", "source", "status_defines"]

_SOURCE = Path(__file__).with_name("runtime.c")
_VERSION = 1
_LOCK = threading.Lock()
_LOADED: dict[Path, object] = {}
#: Why the C loops could not be built or loaded (``None``: they were).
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


#: The loaded library (or ``None``) for the last settings seen (see :func:`runtime`).
_LAST: dict = {}


def runtime():
    """The loaded C loops (a ``ctypes.CDLL`` with typed functions), or
    ``None`` without a C compiler or when they cannot be built or loaded
    (then :data:`RUNTIME_ERROR` says why; :func:`loops` raises it)."""
    global RUNTIME_ERROR
    # every compiled loop asks for this: looking up the compiler and the cache
    # folder each time cost about 1 ms a call, once the settings are the same
    key = tuple(os.environ.get(v) for v in ("CC", "PATH", "SERVODAE_LOOPS_CACHE", "HOME"))
    hit = _LAST.get(key)
    if hit is not None:
        return hit[0]
    cc = c_compiler()
    if cc is None:
        lib, RUNTIME_ERROR = None, no_compiler()
    else:
        d = loops_dir()
        with _LOCK:
            if d not in _LOADED:
                lib, RUNTIME_ERROR = _build(d)
                if lib is not None:  # a failed build is tried again with other settings
                    _LOADED[d] = lib
            lib = _LOADED.get(d)
    _LAST.clear()
    _LAST[key] = (lib,)
    return lib


def _build(d: Path):
    src = source()
    tag = hashlib.sha256(src.encode()).hexdigest()[:16]
    lib, error = load_library(src, d / f"runtime_{tag}.so", "compiled loops", stacklevel=6)
    if lib is not None:
        lib.servodae_runtime_version.restype = _I
        if lib.servodae_runtime_version() != _VERSION:
            return None, f"runtime_{tag}.so has ABI version {lib.servodae_runtime_version()}, not {_VERSION}"
        for name, args in _ARGTYPES.items():
            fn = getattr(lib, name)
            fn.argtypes, fn.restype = args, _I
    return lib, error


def loops():
    """The loaded C loops (:func:`runtime`).

    Raises
    ------
    CompilerError
        Without a C compiler, or when ``runtime.c`` does not build or load:
        the message says why and names the fix.
    """
    lib = runtime()
    if lib is None:
        raise CompilerError(
            f"servodae compiles its time loops with a C compiler, and {RUNTIME_ERROR}; "
            "install one (e.g. apt-get install gcc) or set CC to the C compiler to use"
        )
    return lib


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
