"""Loading the generated kernels and binding them to the compiled loops.

The part of :mod:`.kernels` that a process needs when everything is
compiled: import a sealed kernel module ``k_<key>.py`` from the cache, load
its C twin ``k_<key>.so``, and give it the loops (the C loops of
:mod:`.runtime`, or the Numba loops of :mod:`.loops`).  No SymPy here (and
no Numba unless the Numba kernels or loops are used), so that a solve whose
derivations are cached pays for neither (:mod:`servodae.plan`).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import importlib.util
import pickle
import sys
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cachedir import CacheWarning, cache_dir, loops_dir  # noqa: F401 (cache_dir: for callers)
from ..cachedir import STALE, write_entry
from ..cachedir import damage as _damage, sealed as _sealed
from ..io import write_text
from .cbuild import c_compiler, load_library
from .lazyjit import Deferred
from .runtime import ptr as _ptr

__all__ = ["Kernels", "load_kernels", "generic_loops", "loop"]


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


# -- the shared loops ------------------------------------------------------------------------
_TEMPLATE = Path(__file__).with_name("loops.py")
#: The imported loop module per cache directory, and its compiled loops by name.
_GENERIC: dict[Path, object] = {}
_COMPILED: dict[tuple[Path, str], object] = {}
#: Threads of a sweep import and bind the loops at the same time.
_LOOP_LOCK = threading.RLock()


def generic_loops():
    """The module of the shared loops (:mod:`servodae.codegen.loops`),
    imported from its sealed copy ``loops_<sha>.py`` in
    :func:`~servodae.cachedir.loops_dir` (written when missing or damaged),
    so that Numba compiles and caches the loops once per machine."""
    d = loops_dir()
    with _LOOP_LOCK:
        if d not in _GENERIC:
            _GENERIC[d] = _import_loops(d)
    return _GENERIC[d]


def _import_loops(d: Path):
    text = _TEMPLATE.read_text()
    tag = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = d / f"loops_{tag}.py"
    if not (path.exists() and _check_entry(path)):
        path = write_entry(path, lambda p: write_text(p, _sealed(text, p.name)))
    return _exec_module(f"servodae_loops_{tag}", path)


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


def loop(name: str):
    """The shared loop ``name``, compiled (or loaded from the cache) for its
    one signature on first use; further compilation is disabled, so that no
    argument can make Numba specialise it again."""
    mod = generic_loops()
    k = (Path(mod.__file__), name)
    with _LOOP_LOCK:
        if k not in _COMPILED:
            disp = getattr(mod, name)
            _numba_compile(disp, mod.SIGNATURES[name], Path(mod.__file__))
            disp.disable_compile()
            _COMPILED[k] = disp
    return _COMPILED[k]


#: Why the last C twin could not be built (``None``: it was, or none was asked for).
C_BUILD_ERROR: str | None = None


def _c_library(mod, path: Path):
    """The shared library of ``mod``'s C twin (``k_<key>.so`` beside the
    module, built when missing or damaged), loaded; ``None`` (the Numba
    kernels are used) without a C twin or a compiler, or when the build
    fails.  The library's SHA-256 is kept in ``k_<key>.so.sha256``, written
    before it is moved into place: a library that does not match is built
    again, with a :class:`CacheWarning` (:func:`.cbuild.load_library`)."""
    global C_BUILD_ERROR
    src = getattr(mod, "C_SOURCE", None)
    if src is None or c_compiler() is None:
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


def _first_class(mod, name: str, sig):
    """The kernel ``mod.<name>`` as a first-class function value for the
    loops: compiled (or loaded from the cache) for ``sig`` once, then passed
    by its address (Numba's wrapper address protocol).  Passing the
    dispatcher itself makes Numba resolve the conversion and look the
    address up again on every call: 80 us a call."""
    cache = mod.__dict__.setdefault("_FIRST_CLASS", {})
    if name not in cache:
        from numba.core.types import WrapperAddressProtocol

        clib = getattr(mod, "_CLIB", None)
        if clib is not None:  # the C twin: the same signature, compiled by the C compiler
            import ctypes

            disp = clib  # the library stays loaded with it
            addr = ctypes.cast(getattr(clib, name), ctypes.c_void_p).value
        else:
            disp = getattr(mod, name)
            _numba_compile(disp, sig, Path(mod.__file__))
            cres = disp.overloads[sig.args]
            addr = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)

        class FirstClass(WrapperAddressProtocol):
            kernel = disp  # the compiled library stays alive with it

            def __wrapper_address__(self):
                return addr

            def signature(self):
                return sig

        cache[name] = FirstClass()
    return cache[name]


def _out(a, dtype, ndim: int, what: str):
    """``a`` if it can be written by a loop (the compiled entry point does
    not check types), else a TypeError."""
    if not (isinstance(a, np.ndarray) and a.dtype == dtype and a.ndim == ndim and a.flags.c_contiguous and a.flags.writeable):
        raise TypeError(f"{what} must be a writable C-contiguous {np.dtype(dtype).name} array with {ndim} dimension(s)")
    return a


def _sized(a, size: int, what: str, exact: bool = False):
    """``a`` as float64 C-contiguous if it has at least (``exact``: just)
    ``size`` entries per row: the kernels read and write fixed offsets of
    raw pointers, and the loops take the number of unknowns from ``hist``
    and ``y0``."""
    a = _f1(a)
    have = a.shape[-1] if a.ndim else 1
    if have < size or (exact and have != size):
        raise ValueError(f"{what} has {have} entries per row; the kernels need {size}")
    return a


_F8, _I8 = np.dtype(np.float64), np.dtype(np.int64)


class _NumbaLoops:
    """The Numba loops of :mod:`.loops` with a module's kernels as
    first-class functions, bound on first use (the compiled entry point and
    the kernels' addresses: through the dispatcher, typing the first-class
    arguments alone took 20 us a call).  Arguments already checked."""

    name = "Numba"
    _KINDS = {"_resjac_p": "RESJAC", "_newton_p": "NEWTON", "_blk_p": "BLOCK"}

    def __init__(self, mod, hpow):
        self.mod, self.hpow = mod, hpow
        self.nd, self.ncond = int(mod.ND), int(mod.NCOND)
        self._bound: dict = {}

    def _bind(self, name, *kernels):
        if name not in self._bound:
            sigs = generic_loops().SIGNATURES
            generic = name if name in sigs else "call_pointwise" if name.startswith("call_") else "pointwise_run"
            entry = loop(generic).overloads[sigs[generic].args].entry_point
            self._bound[name] = entry, [_first_class(self.mod, k, getattr(generic_loops(), self._KINDS.get(k, "POINTWISE"))) for k in kernels]
        return self._bound[name]

    def bdf(self, alpha, h, hist, gam, par, tol, maxit, Y, info, finfo, stats):
        run, (nw, adm) = self._bind("bdf_run", "_newton_p", "_adm_p")
        run(nw, adm, self.hpow, self.nd, self.ncond, alpha, h, hist, gam, par, tol, maxit, Y, info, finfo, stats)

    def radau(self, h, y0, gam, par, W, cc, tol, maxit, Y, info, finfo, stats):
        run, (rj, adm) = self._bind("radau_run", "_resjac_p", "_adm_p")
        run(rj, adm, self.hpow, self.nd, self.ncond, h, y0, gam, par, W, cc, tol, maxit, Y, info, finfo, stats)

    def block(self, ts, gam, par, y0, tol, maxit, Y, info, finfo, stats):
        run, (blk, adm) = self._bind("block_run", "_blk_p", "_adm_p")
        m = self.mod
        run(blk, adm, self.ncond, int(m.NBLK), int(m.BLK_SIZE), m.BLK_ROWS, m.BLK_COLS, m.BLK_LINEAR, ts, gam, par, y0, tol, maxit, Y, info, finfo, stats)

    def pointwise_run(self, kernel, Y, gam, par, O):
        run, (k,) = self._bind(kernel[:-2] + "_run", kernel)
        run(k, Y, gam, par, O)

    def resjac(self, y, yp, gam, par, r, Jy, Jyp):
        call, (rj,) = self._bind("call_resjac", "_resjac_p")
        return call(rj, y, yp, gam, par, r, Jy, Jyp)

    def point(self, kernel, y, gam, par, out):
        call, (k,) = self._bind("call" + kernel[:-2], kernel)
        return call(k, y, gam, par, out)


class _CLoops:
    """The C loops of ``runtime.c`` (:mod:`.runtime`) with a module's C
    kernels by address: no Numba in the process.  Arguments already checked."""

    name = "C"

    def __init__(self, mod, hpow, lib):
        from . import runtime

        self.mod, self.hpow, self.lib, self.check = mod, hpow, lib, runtime.check
        self.n, self.nd, self.ncond = int(mod.N), int(mod.ND), int(mod.NCOND)
        clib = mod._CLIB
        self.fn = {k: getattr(clib, k) for k in ("_newton_p", "_resjac_p", "_adm_p", "_adm_values_p", "_outputs_p", "_blk_p")}
        for f in self.fn.values():
            f.restype = ctypes.c_int64
        self.addr = {k: ctypes.cast(f, ctypes.c_void_p).value for k, f in self.fn.items()}
        self.tables = tuple(np.ascontiguousarray(getattr(mod, k), dtype=t) for k, t in (("BLK_ROWS", np.int64), ("BLK_COLS", np.int64), ("BLK_LINEAR", np.uint8)))

    def bdf(self, alpha, h, hist, gam, par, tol, maxit, Y, info, finfo, stats):
        a, P = self.addr, _ptr
        rc = self.lib.bdf_run(a["_newton_p"], a["_adm_p"], P(self.hpow), self.nd, self.ncond, P(alpha), alpha.size, h, P(hist), hist.shape[0], self.n,
                              P(gam), gam.shape[1], P(par), tol, maxit, P(Y), Y.shape[0], P(info), P(finfo), P(stats))
        self.check(rc, "bdf_run")

    def radau(self, h, y0, gam, par, W, cc, tol, maxit, Y, info, finfo, stats):
        a, P = self.addr, _ptr
        rc = self.lib.radau_run(a["_resjac_p"], a["_adm_p"], P(self.hpow), self.nd, self.ncond, h, P(y0), self.n, P(gam), gam.shape[1], P(par), P(W), P(cc),
                                tol, maxit, P(Y), Y.shape[0], P(info), P(finfo), P(stats))
        self.check(rc, "radau_run")

    def block(self, ts, gam, par, y0, tol, maxit, Y, info, finfo, stats):
        a, P, (rows, cols, lin) = self.addr, _ptr, self.tables
        rc = self.lib.block_run(a["_blk_p"], a["_adm_p"], self.ncond, int(self.mod.NBLK), int(self.mod.BLK_SIZE), P(rows), P(cols), P(lin), P(ts), P(gam), gam.shape[1],
                                P(par), P(y0), self.n, tol, maxit, P(Y), Y.shape[0], P(info), P(finfo), P(stats))
        self.check(rc, "block_run")

    def pointwise_run(self, kernel, Y, gam, par, O):
        self.lib.pointwise_run(self.addr[kernel], _ptr(Y), Y.shape[1], Y.shape[0], _ptr(gam), gam.shape[1], _ptr(par), _ptr(O), O.shape[1])

    def resjac(self, y, yp, gam, par, r, Jy, Jyp):
        return int(self.fn["_resjac_p"](*[ctypes.c_void_p(_ptr(a)) for a in (y, yp, gam, par, r, Jy, Jyp)]))

    def point(self, kernel, y, gam, par, out):
        return int(self.fn[kernel](*[ctypes.c_void_p(_ptr(a)) for a in (y, gam, par, out)]))


def _attach_loops(mod) -> None:
    """Give a generated module the loops with its kernels bound:
    ``bdf_run``, ``radau_run``, ``block_run``, ``outputs_run``,
    ``adm_values_run`` (their arguments as documented in
    :mod:`servodae.codegen.loops`, without the kernels and the tables),
    and the kernels on arrays for Python callers: ``_resjac(y, yp, gam,
    par, r, Jy, Jyp)``, ``_outputs(y, gam, par, o)``, ``_adm_values(y, gam,
    par, v)``, ``_adm(y, gam, par, v)``.  Every array is checked against the
    module's sizes first: the kernels take raw pointers.

    The loops are the C loops (:class:`_CLoops`) for the C kernels when the
    library builds, else the Numba loops (:class:`_NumbaLoops`); a call
    costs a few microseconds either way.  ``mod._LOOPS`` says which."""
    hpow = _f1(mod.HPOW)
    n, nd, ncond, nin, npar, nout = (int(getattr(mod, k)) for k in ("N", "ND", "NCOND", "NIN", "NPAR", "NOUT"))
    impl = None
    if getattr(mod, "_CLIB", None) is not None:
        from . import runtime

        lib = runtime.runtime()
        if lib is not None:
            impl = _CLoops(mod, hpow, lib)
    impl = impl or _NumbaLoops(mod, hpow)
    mod._LOOPS = impl.name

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
        return impl.resjac(y, _sized(yp, nd, "yp"), gam, par, r, Jy, Jyp)

    def pointwise(name, size):
        def kernel(y, gam, par, out):
            if _out(out, _F8, 1, "out").size < size:
                raise ValueError(f"out has {out.size} entries; the kernel writes {size}")
            return impl.point(name + "_p", *point(y, gam, par), out)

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
        f.__doc__ = f"``{f.__name__}`` of :mod:`servodae.codegen.loops` with the kernels of this module."
        setattr(mod, f.__name__, f)
