"""Building and loading C shared libraries for the disk cache: the compiled
loops (:mod:`.runtime`) and the kernels' C twins (:mod:`.kernels`).

No SymPy and no Numba here: a process that finds everything compiled loads
libraries with ``ctypes`` and pays for neither.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path

from ..cachedir import CacheWarning, write_entry
from ..errors import ServoDAEError
from ..io import atomic_path, write_text

__all__ = ["CompilerError", "c_compiler", "no_compiler", "compile_c", "load_library", "C_OPT_LIMIT"]

#: One compiler run at a time (the threads of a sweep import kernels together).
CC_LOCK = threading.Lock()

#: C sources longer than this are compiled without optimization (-O0).
#: The kernels are straight-line code dominated by sin, cos, sqrt and
#: divisions, and gcc's optimization of one long function grows faster
#: than linearly with its length.  Measured on this 2-core machine (kernels
#: of the SymEngine printers, a ``_newton_p`` call in a C harness):
#:
#: ========================================  ======  ====================  ===================
#: kernel (C source)                          chars   compile -O0/-O1/-O2   call -O0/-O1/-O2
#: ========================================  ======  ====================  ===================
#: double pendulum, exact form                456 k   0.98 / 61 / 76 s      13.1 us / - / -
#: rotary, projected index-3 form (P1)-(P3)    84 k   0.21 / 1.96 / 2.46 s  0.93 / 1.79 / 1.03 us
#: rotary, minimally extended (21a)-(21e)      56 k   0.22 / 1.47 / 1.94 s  1.31 / 1.00 / 1.34 us
#: rotary, index-5 form (23a)-(23b)            37 k   0.21 / 0.75 / 1.00 s  0.67 / 0.65 / 0.58 us
#: rotary, flat index-1 form (13a)-(13d)       27 k   0.18 / 0.46 / 0.64 s  0.87 / 0.77 / 0.67 us
#: ========================================  ======  ====================  ===================
#:
#: One ``_newton_p`` call is as fast at -O0 for the forms above 30 kB, but
#: the cached ``servodae reproduce``, whose convergence studies run those
#: forms (Radau's residual and Jacobians too), was faster with them at -O2
#: (alternating runs: 13.45, 11.17, 10.79 s against 14.05, 14.10, 11.14 s
#: at a 30 kB limit).  A fresh ``reproduce`` has room for their 4-5 s of
#: compilation, the cached one does not: only the double pendulum's exact
#: form, where -O2 would cost a minute, is compiled at -O0.
C_OPT_LIMIT = 200_000

#: ``-ffp-contract=off``: no fused multiply-adds (gcc contracts by default on
#: targets that have them, e.g. aarch64; LLVM, under Numba, does not), so
#: that the C kernels compute what the Numba kernels compute, bit for bit.
C_FLAGS = ("-fPIC", "-shared", "-ffp-contract=off")


class CompilerError(ServoDAEError, RuntimeError):
    """No C compiler for the time loops (:mod:`.runtime`), or they do not
    build: the message names the fix."""


def c_compiler() -> str | None:
    """The C compiler for the loops and the kernels' C twins: ``$CC`` or
    ``cc``, if it is on the path; else ``None`` (:func:`no_compiler` says why)."""
    return shutil.which(os.environ.get("CC") or "cc")


def no_compiler() -> str:
    """Why :func:`c_compiler` found none, in the words of an error message."""
    cc = os.environ.get("CC")
    return f"CC={cc} is not a program on the path" if cc else "no C compiler was found (cc is not on the path and CC is not set)"


def compile_c(cc: str, src: str, lib: Path, sums: Path) -> str | None:
    """Compile ``src`` into the shared library ``lib`` (atomically; its
    SHA-256 is written to ``sums`` first, so that another process that finds
    the library finds its checksum too); the compiler's complaint, or the
    error of writing ``lib``, when that fails.  ``-O2`` (``-O0`` above
    :data:`C_OPT_LIMIT` characters) without ``-ffast-math``: IEEE arithmetic
    as in the Numba functions (``error_model='numpy'``), so that the loops'
    checks for non-finite values see what happened."""
    try:
        _write_library(lib, sums, _compiled(cc, src, lib.stem))
    except (OSError, RuntimeError, subprocess.SubprocessError) as e:
        return " ".join(str(e).split())[:300]
    return None


def _compiled(cc: str, src: str, stem: str) -> bytes:
    """The shared library of ``src``, compiled in a temporary directory (so
    that a full cache is an ``OSError`` of writing it, not a compiler's
    complaint); ``RuntimeError`` with the compiler's last line."""
    with tempfile.TemporaryDirectory(prefix="servodae-cc-") as d:
        c_file, built = Path(d) / (stem + ".c"), Path(d) / (stem + ".so")
        c_file.write_text(src)
        opt = "-O2" if len(src) <= C_OPT_LIMIT else "-O0"
        res = subprocess.run([cc, opt, *C_FLAGS, "-o", str(built), str(c_file), "-lm"], capture_output=True, text=True, timeout=600)
        if res.returncode != 0:
            raise RuntimeError((res.stderr or res.stdout).strip().splitlines()[-1:] or ["failed"])
        return built.read_bytes()


def _write_library(lib: Path, sums: Path, data: bytes) -> None:
    with atomic_path(lib) as tmp:
        tmp.write_bytes(data)
        write_text(sums, hashlib.sha256(data).hexdigest() + "\n")


def _sums(lib: Path) -> Path:
    return lib.with_suffix(lib.suffix + ".sha256")


def _identity(src: str, lib: Path) -> str:
    """What the library ``lib`` of ``src`` says it is (``servodae_library_id``):
    its file name and the SHA-256 of its source, so that a library swapped
    with another, or replaced by one built from other code, is recognized
    without loading it."""
    return f"servodae library {lib.name} {hashlib.sha256(src.encode()).hexdigest()[:20]}"


def _damage(lib: Path, sums: Path, ident: bytes) -> str | None:
    """What is wrong with the built library ``lib``, or ``None``."""
    try:
        data = lib.read_bytes()
        ok = sums.exists() and sums.read_text().strip() == hashlib.sha256(data).hexdigest()
    except OSError as e:
        return f"unreadable: {e.strerror}"
    if not ok:
        return "its SHA-256 does not match"
    if ident + b"\0" not in data:
        return "it does not name itself as built from this source: swapped, replaced or built by an earlier servodae"
    return None


def load_library(src: str, lib: Path, what: str, stacklevel: int = 4):
    """``(library, None)``: the shared library ``lib`` of the C source
    ``src``, built when missing or damaged (its SHA-256, kept in
    ``<lib>.sha256``, does not match, it does not carry its own name and
    source hash, :func:`_identity`, or it does not load: one
    :class:`CacheWarning`), loaded; ``(None, why)`` without a compiler or
    when the build or the load fails.  When ``lib`` cannot be written (a
    full disk), it is written into the temporary cache of
    :func:`servodae.cachedir.write_entry` (one warning)."""
    import ctypes

    cc = c_compiler()
    if cc is None:
        return None, no_compiler()
    ident = _identity(src, lib)
    full = src + f'\n__attribute__((used)) const char servodae_library_id[] = "{ident}";\n'
    with CC_LOCK:
        for attempt in (1, 2):
            why = _damage(lib, _sums(lib), ident.encode()) if lib.exists() else "missing"
            if why != "missing" and why is not None:
                warnings.warn(f"{what} {lib} is damaged ({why}); it is compiled again", CacheWarning, stacklevel=stacklevel)
                with contextlib.suppress(OSError):
                    lib.unlink()
            if why is not None:
                try:
                    data = _compiled(cc, full, lib.stem)
                    lib = write_entry(lib, lambda p: _write_library(p, _sums(p), data))
                except (OSError, RuntimeError, subprocess.SubprocessError) as e:
                    return None, f"{lib.name}: {' '.join(str(e).split())[:300]}"
            try:
                return ctypes.CDLL(str(lib)), None
            except OSError as e:  # garbage with a matching checksum, another architecture's library
                if attempt == 2:
                    return None, f"{lib.name}: {e}"
                warnings.warn(f"{what} {lib} is damaged (it does not load: {e}); it is compiled again", CacheWarning, stacklevel=stacklevel)
                with contextlib.suppress(OSError):
                    lib.unlink()
    return None, f"{lib.name}: not loaded"  # pragma: no cover - the loop returns
