"""Loading the generated kernels and binding them to the compiled loops.

The part of :mod:`.kernels` that a process needs when everything is
compiled: import a sealed kernel module ``k_<key>.py`` from the cache, load
its C twin ``k_<key>.so``, and bind the loops of ``runtime.c``
(:mod:`.runtime`, the one loop runtime) to its kernels by address.  No
SymPy here, and no Numba unless the Numba kernels are used, so that a solve
whose derivations are cached pays for neither (:mod:`servodae.plan`).

Two kernel backends, both feeding the same C loops through C-callable
addresses: the generated C twin (the default), and the module's Numba
functions through the C wrapper Numba compiles for each of them
(``fndesc.llvm_cfunc_wrapper_name``), used with ``SERVODAE_KERNELS=numba``,
when the C twin does not build, or when an expression has no C form.  Both
give the same numbers (``tests/test_runtime.py``, every catalogue
model).
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import os
import pickle
import sys
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cachedir import CacheWarning, cache_dir  # noqa: F401 (cache_dir: for callers)
from ..cachedir import STALE
from ..cachedir import damage as _damage
from . import runtime
from .cbuild import c_compiler, load_library
from .lazyjit import Deferred
from .runtime import ptr as _ptr

__all__ = ["Kernels", "load_kernels", "kernel_backend"]


def _numba_files(path: Path) -> list[Path]:
    return sorted((path.parent / "__pycache__").glob(f"{path.stem}.*.nb[ic]"))


def _numba_damage(path: Path) -> str | None:
    """The first Numba cache file of the imported module ``path`` that Numba
    could not read (an index ``.nbi`` and the data ``.nbc`` it lists), or
    ``None``."""
    import numba

    for nbi in (f for f in _numba_files(path) if f.suffix == ".nbi"):
        at = nbi
        try:
            with open(nbi, "rb") as fh:
                version = pickle.load(fh)
                rest = fh.read()
            if version != numba.__version__:
                continue  # Numba ignores (and rewrites) another version's index
            _stamp, overloads = pickle.loads(rest)
            for name in overloads.values():
                at = nbi.parent / name
                if at.exists():
                    pickle.loads(at.read_bytes())
        except Exception:  # whatever garbled bytes make pickle raise
            return at.name
    return None


def _check_entry(path: Path) -> bool:
    """Whether the cached module ``path`` may be imported; a damaged one is
    removed with its Numba files, with one :class:`CacheWarning`
    (``False``: generate it again)."""
    why = _damage(path)
    if why is None:
        return True
    if why != STALE:  # an earlier servodae's entry is made again quietly
        warnings.warn(f"kernel cache entry {path} is damaged ({why}); it is generated again", CacheWarning, stacklevel=3)
    for f in [path, *_numba_files(path), path.with_suffix(".so"), path.with_suffix(".so.sha256")]:
        with contextlib.suppress(OSError):  # a read-only cache: written elsewhere (write_entry)
            f.unlink(missing_ok=True)
    return False


def _check_numba_files(path: Path) -> None:
    """Remove the Numba cache files of the imported module ``path`` when one
    cannot be read (Numba compiles again), with one :class:`CacheWarning`.
    Numba reads them only at a function's first call, after this.  Numba's
    own temporaries of a killed process (``*.nbi.tmp.<uid>``) are removed
    once they are older than a minute."""
    from ..io import STALE_AFTER

    for tmp in (path.parent / "__pycache__").glob(f"{path.stem}.*.nb[ic].tmp.*"):
        with contextlib.suppress(OSError):
            if time.time() - tmp.stat().st_mtime > STALE_AFTER:
                tmp.unlink()
    bad = _numba_damage(path)
    if bad is not None:
        warnings.warn(
            f"Numba cache of {path.name} is damaged ({path.parent / '__pycache__' / bad} cannot be read); it is compiled again",
            CacheWarning,
            stacklevel=3,
        )
        for f in _numba_files(path):
            f.unlink(missing_ok=True)


@dataclass
class Kernels:
    """Compiled kernels and loops of one DAE (see module docstring)."""

    module: object
    n: int
    nd: int
    output_names: tuple
    condition_names: tuple
    path: Path
    key: str = ""


_LOADED: dict[str, Kernels] = {}


def load_kernels(key: str, output_names, condition_names) -> Kernels:
    """Import the generated module ``k_<key>.py`` from the cache.

    Raises
    ------
    OSError
        If the module is missing, or was damaged (it is then removed, with a
        :class:`CacheWarning`, so that :func:`compile_dae` writes it again).
    """
    if key in _LOADED:
        return _LOADED[key]
    path = cache_dir() / f"k_{key}.py"
    if not path.exists():
        raise OSError(f"kernel module {path} is missing")
    if not _check_entry(path):
        raise OSError(f"kernel module {path} was damaged and is removed")
    return _import(key, path, output_names, condition_names)


def _exec_module(modname: str, path: Path):
    """Import a sealed cache file as module ``modname``: compiled from the
    checked source, not through a .pyc (which is not checked); then its
    Numba cache files are checked (their data refers to the module)."""
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    code = compile(path.read_bytes(), str(path), "exec", dont_inherit=True)
    sys.modules[modname] = mod
    exec(code, mod.__dict__)
    if any(isinstance(v, Deferred) for v in mod.__dict__.values()):
        mod._BEFORE_NUMBA = lambda: _check_numba_files(path)  # when the deferred functions are first used
    else:
        _check_numba_files(path)
    return mod


def _import(key: str, path: Path, output_names, condition_names) -> Kernels:
    mod = _exec_module(f"servodae_kernels_{key}", path)
    mod._CLIB = _c_library(mod, path)
    _attach_loops(mod)
    k = Kernels(mod, mod.N, mod.ND, tuple(output_names), tuple(condition_names), path, key)
    _LOADED[key] = k
    return k


#: Directories where Numba could not write its cache files (warned once each).
_NUMBA_UNWRITABLE: set = set()


def _numba_compile(disp, sig, path: Path) -> None:
    """``disp.compile(sig)``; when Numba cannot write its cache files
    beside ``path`` (a full disk: Numba raises the ``OSError`` after it has
    compiled), the function is used from memory, with one
    :class:`CacheWarning` per directory."""
    try:
        disp.compile(sig)
    except OSError as e:
        where = path.parent / "__pycache__"
        if where not in _NUMBA_UNWRITABLE:
            _NUMBA_UNWRITABLE.add(where)
            warnings.warn(
                f"kernel cache {where} cannot be written ({e.strerror or e}); Numba's compiled functions are kept in memory "
                "for this run (compiled again each run): free space there or set SERVODAE_CACHE to a writable directory",
                CacheWarning,
                stacklevel=4,
            )
        disp.compile(sig)  # the overload compiled before the failed save


#: Why the last C twin could not be built (``None``: it was, or none was asked for).
C_BUILD_ERROR: str | None = None


def kernel_backend() -> str:
    """The kernels wanted: ``"numba"`` with ``SERVODAE_KERNELS=numba``,
    else ``"c"`` (the C twin; the Numba functions when it cannot be had)."""
    return "numba" if os.environ.get("SERVODAE_KERNELS", "").strip().lower() == "numba" else "c"


def _c_library(mod, path: Path):
    """The shared library of ``mod``'s C twin (``k_<key>.so`` beside the
    module, built when missing or damaged), loaded; ``None`` (the Numba
    kernels are used) without a C twin, with ``SERVODAE_KERNELS=numba``, or
    when the build fails.  The library's SHA-256 is kept in
    ``k_<key>.so.sha256``, written before it is moved into place: a library
    that does not match is built again, with a :class:`CacheWarning`
    (:func:`.cbuild.load_library`)."""
    global C_BUILD_ERROR
    src = getattr(mod, "C_SOURCE", None)
    if src is None or kernel_backend() == "numba" or c_compiler() is None:
        return None
    lib, error = load_library(src, path.with_suffix(".so"), "kernel library", stacklevel=5)
    if error is not None:
        if error != C_BUILD_ERROR:  # not silently: the Numba kernels cost seconds to compile
            warnings.warn(
                f"kernel library {path.with_suffix('.so')} could not be built or loaded ({error}); the Numba kernels are used: "
                "check the C compiler ($CC or cc), or set SERVODAE_KERNELS=numba to use Numba without trying",
                CacheWarning,
                stacklevel=5,
            )
        C_BUILD_ERROR = error
    return lib


def _f1(a):
    return np.ascontiguousarray(a, dtype=np.float64)


#: The kernels of a generated module (:mod:`.kernels`) and their arguments,
#: each returning an int64: ``P`` the data pointer of a float64 array,
#: ``F`` a float64, ``I`` an int64 (the function pointer types of ``runtime.c``).
KERNEL_ARGS = {
    "_resjac_p": "PPPPPPP",  # (y, yp, gam, par, r, Jy, Jyp)
    "_newton_p": "PPPPFPPP",  # (y, yp, gam, par, c0, r, A, d)
    "_adm_p": "PPPP",  # (y, gam, par, v)
    "_adm_values_p": "PPPP",
    "_outputs_p": "PPPP",  # (y, gam, par, o)
    "_blk_p": "IPPPPP",  # (k, y, gam, par, r, J)
}
_CTYPES = {"P": ctypes.c_void_p, "F": ctypes.c_double, "I": ctypes.c_int64}
#: ctypes function types of the kernels, for the calls from Python.
_PROTOTYPES = {k: ctypes.CFUNCTYPE(ctypes.c_int64, *(_CTYPES[c] for c in v)) for k, v in KERNEL_ARGS.items()}
#: Threads of a sweep bind the kernels of one module at the same time.
_BIND_LOCK = threading.RLock()


def _kernel_address(mod, name: str) -> int:
    """The address of the C-callable kernel ``mod.<name>``: the C twin's
    function, or the C wrapper of the Numba function (compiled, or loaded
    from Numba's cache, for its one signature, then kept alive by the
    module's dispatcher)."""
    clib = getattr(mod, "_CLIB", None)
    if clib is not None:
        return ctypes.cast(getattr(clib, name), ctypes.c_void_p).value
    from numba import types

    t = {"P": types.CPointer(types.float64), "F": types.float64, "I": types.int64}
    sig = types.int64(*(t[c] for c in KERNEL_ARGS[name]))
    _numba_compile(getattr(mod, name), sig, Path(mod.__file__))
    disp = getattr(mod, name)  # the dispatcher (no longer the deferred placeholder)
    cres = disp.overloads[sig.args]
    return cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)


def _out(a, dtype, ndim: int, what: str):
    """``a`` if it can be written by a loop (the compiled entry point does
    not check types), else a TypeError."""
    if not (isinstance(a, np.ndarray) and a.dtype == dtype and a.ndim == ndim and a.flags.c_contiguous and a.flags.writeable):
        raise TypeError(f"{what} must be a writable C-contiguous {np.dtype(dtype).name} array with {ndim} dimension(s)")
    return a


def _sized(a, size: int, what: str, exact: bool = False):
    """``a`` as float64 C-contiguous if it has at least (``exact``: just)
    ``size`` entries per row: the kernels read and write fixed offsets of
    raw pointers."""
    a = _f1(a)
    have = a.shape[-1] if a.ndim else 1
    if have < size or (exact and have != size):
        raise ValueError(f"{what} has {have} entries per row; the kernels need {size}")
    return a


_F8, _I8 = np.dtype(np.float64), np.dtype(np.int64)


class _Loops:
    """The loops of ``runtime.c`` (:mod:`.runtime`) with one module's
    kernels by address (:func:`_kernel_address`, looked up on first use: a
    Numba kernel is compiled only when a loop needs it).  Arguments already
    checked."""

    def __init__(self, mod, hpow, lib):
        self.mod, self.hpow, self.lib, self.check = mod, hpow, lib, runtime.check
        self.n, self.nd, self.ncond = int(mod.N), int(mod.ND), int(mod.NCOND)
        self.tables = tuple(np.ascontiguousarray(getattr(mod, k), dtype=t) for k, t in (("BLK_ROWS", np.int64), ("BLK_COLS", np.int64), ("BLK_LINEAR", np.uint8)))
        self.addr: dict[str, int] = {}
        self.fn: dict[str, object] = {}

    def a(self, name: str) -> int:
        if name not in self.addr:
            with _BIND_LOCK:
                if name not in self.addr:
                    self.addr[name] = _kernel_address(self.mod, name)
        return self.addr[name]

    def call(self, name: str, *arrays) -> int:
        """One kernel call from Python (ctypes, the GIL released)."""
        if name not in self.fn:
            self.fn[name] = _PROTOTYPES[name](self.a(name))
        return int(self.fn[name](*[_ptr(x) for x in arrays]))

    def bdf(self, alpha, h, hist, gam, par, tol, maxit, Y, info, finfo, stats):
        a, P = self.a, _ptr
        rc = self.lib.bdf_run(a("_newton_p"), a("_adm_p"), P(self.hpow), self.nd, self.ncond, P(alpha), alpha.size, h, P(hist), hist.shape[0], self.n,
                              P(gam), gam.shape[1], P(par), tol, maxit, P(Y), Y.shape[0], P(info), P(finfo), P(stats))
        self.check(rc, "bdf_run")

    def radau(self, h, y0, gam, par, W, cc, tol, maxit, Y, info, finfo, stats):
        a, P = self.a, _ptr
        rc = self.lib.radau_run(a("_resjac_p"), a("_adm_p"), P(self.hpow), self.nd, self.ncond, h, P(y0), self.n, P(gam), gam.shape[1], P(par), P(W), P(cc),
                                tol, maxit, P(Y), Y.shape[0], P(info), P(finfo), P(stats))
        self.check(rc, "radau_run")

    def block(self, ts, gam, par, y0, tol, maxit, Y, info, finfo, stats):
        a, P, (rows, cols, lin) = self.a, _ptr, self.tables
        rc = self.lib.block_run(a("_blk_p"), a("_adm_p"), self.ncond, int(self.mod.NBLK), int(self.mod.BLK_SIZE), P(rows), P(cols), P(lin), P(ts), P(gam), gam.shape[1],
                                P(par), P(y0), self.n, tol, maxit, P(Y), Y.shape[0], P(info), P(finfo), P(stats))
        self.check(rc, "block_run")

    def pointwise_run(self, kernel, Y, gam, par, O):
        self.lib.pointwise_run(self.a(kernel), _ptr(Y), Y.shape[1], Y.shape[0], _ptr(gam), gam.shape[1], _ptr(par), _ptr(O), O.shape[1])


def _attach_loops(mod) -> None:
    """Give a generated module the loops of ``runtime.c`` with its kernels
    bound: ``bdf_run``, ``radau_run``, ``block_run``, ``outputs_run``,
    ``adm_values_run`` (their arguments as documented in ``runtime.c``,
    without the kernels, the sizes and the tables), and the kernels on
    arrays for Python callers: ``_resjac(y, yp, gam, par, r, Jy, Jyp)``,
    ``_outputs(y, gam, par, o)``, ``_adm_values(y, gam, par, v)``,
    ``_adm(y, gam, par, v)``.  Every array is checked against the module's
    sizes first: the kernels take raw pointers.  ``mod._KERNELS`` says
    which kernels (``"C"`` or ``"Numba"``).

    Raises
    ------
    CompilerError
        Without a C compiler for the loops (:func:`.runtime.loops`).
    """
    lib = runtime.loops()
    hpow = _f1(mod.HPOW)
    n, nd, ncond, nin, npar, nout = (int(getattr(mod, k)) for k in ("N", "ND", "NCOND", "NIN", "NPAR", "NOUT"))
    impl = _Loops(mod, hpow, lib)
    mod._KERNELS = "C" if getattr(mod, "_CLIB", None) is not None else "Numba"

    def rows(Y, width, what):
        if _out(Y, _F8, 2, what).shape[1] != width:
            raise ValueError(f"{what} has {Y.shape[1]} columns; the kernels need {width}")
        return Y

    def status(Y, info, finfo, stats):
        return rows(Y, n, "Y"), _out(info, _I8, 1, "info"), _out(finfo, _F8, 1, "finfo"), _out(stats, _I8, 1, "stats")

    def inputs(gam, par, npts):
        gam, par = _sized(gam, nin, "gam"), _sized(par, npar, "par")
        if gam.ndim != 2 or gam.shape[0] < npts:
            raise ValueError(f"gam must have a row for each of the {npts} points")
        return gam, par

    def point(y, gam, par):
        return _sized(y, n, "y"), _sized(gam, nin, "gam"), _sized(par, npar, "par")

    def bdf_run(alpha, h, hist, gam, par, tol, maxit, Y, info, finfo, stats):
        st = status(Y, info, finfo, stats)
        impl.bdf(_f1(alpha), float(h), _sized(hist, n, "hist", exact=True), *inputs(gam, par, Y.shape[0]), float(tol), int(maxit), *st)

    def radau_run(h, y0, gam, par, W, cc, tol, maxit, Y, info, finfo, stats):
        st = status(Y, info, finfo, stats)
        impl.radau(float(h), _sized(y0, n, "y0", exact=True), *inputs(gam, par, 3 * Y.shape[0]), _f1(W), _f1(cc), float(tol), int(maxit), *st)

    def block_run(ts, gam, par, y0, tol, maxit, Y, info, finfo, stats):
        st = status(Y, info, finfo, stats)
        ts = _f1(ts)
        if ts.shape != (Y.shape[0],):
            raise ValueError(f"ts has shape {ts.shape}; Y has {Y.shape[0]} rows")
        impl.block(ts, *inputs(gam, par, Y.shape[0]), _sized(y0, n, "y0", exact=True), float(tol), int(maxit), *st)

    def pointwise_run(kernel, width, what):
        def run(Y, gam, par, O):
            Y = _sized(Y, n, "Y", exact=True)
            gam, par = inputs(gam, par, Y.shape[0])
            if rows(O, width, what).shape[0] < Y.shape[0]:
                raise ValueError(f"{what} must have a row for each of the {Y.shape[0]} points")
            impl.pointwise_run(kernel, Y, gam, par, O)

        return run

    def _resjac(y, yp, gam, par, r, Jy, Jyp):
        y, gam, par = point(y, gam, par)
        for a, shape, what in ((r, (n,), "r"), (Jy, (n, n), "Jy"), (Jyp, (n, nd), "Jyp")):
            if _out(a, _F8, len(shape), what).shape != shape:
                raise ValueError(f"{what} has shape {a.shape}; the kernels need {shape}")
        return impl.call("_resjac_p", y, _sized(yp, nd, "yp"), gam, par, r, Jy, Jyp)

    def pointwise(name, size):
        def kernel(y, gam, par, out):
            if _out(out, _F8, 1, "out").size < size:
                raise ValueError(f"out has {out.size} entries; the kernel writes {size}")
            return impl.call(name + "_p", *point(y, gam, par), out)

        kernel.__name__ = name
        return kernel

    outputs_run = pointwise_run("_outputs_p", nout, "O")
    adm_values_run = pointwise_run("_adm_values_p", ncond, "V")
    outputs_run.__name__, adm_values_run.__name__ = "outputs_run", "adm_values_run"
    mod._resjac = _resjac
    mod._outputs = pointwise("_outputs", nout)
    mod._adm_values = pointwise("_adm_values", ncond)
    mod._adm = pointwise("_adm", ncond)
    for f in (bdf_run, radau_run, block_run, outputs_run, adm_values_run):
        f.__doc__ = f"``{f.__name__}`` of ``runtime.c`` (:mod:`servodae.codegen.runtime`) with the kernels of this module."
        setattr(mod, f.__name__, f)
