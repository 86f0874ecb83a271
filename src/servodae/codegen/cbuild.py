"""Building and loading C shared libraries for the disk cache: the kernels'
C twins (:mod:`.kernels`) and the compiled loops (:mod:`.runtime`).

No SymPy and no Numba here: a process that finds everything compiled loads
libraries with ``ctypes`` and pays for neither.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path

from ..cachedir import CacheWarning
from ..io import atomic_path, write_text

__all__ = ["c_compiler", "compile_c", "load_library", "C_OPT_LIMIT"]

#: One compiler run at a time (the threads of a sweep import kernels together).
CC_LOCK = threading.Lock()

#: C sources longer than this are compiled without optimization (-O0).
#: gcc's register allocation grows faster than linearly with the length of
#: one straight-line function: the double pendulum's exact form (490 kB of
#: C) takes 44 s at -O2 and 41 s at -O1 (IRA and LRA three quarters of it;
#: no -fira-* setting helped), 1.1 s at -O0; a crane's forms (10-70 kB)
#: 0.05-1.7 s at -O2.  At -O0 that kernel's exact solve on 20,001 points
#: takes 28 ms, against 23 ms with the Numba kernel (which compiles in 20 s).
C_OPT_LIMIT = 200_000

#: ``-ffp-contract=off``: no fused multiply-adds (gcc contracts by default on
#: targets that have them, e.g. aarch64; LLVM, under Numba, does not), so
#: that the C twins compute what the Numba functions compute, bit for bit.
C_FLAGS = ("-fPIC", "-shared", "-ffp-contract=off")


def c_compiler() -> str | None:
    """The C compiler for the kernels' C twins and the loops: ``$CC`` or
    ``cc``, if it is on the path and ``SERVODAE_KERNELS`` is not ``numba``;
    else ``None``."""
    if os.environ.get("SERVODAE_KERNELS", "").strip().lower() == "numba":
        return None
    return shutil.which(os.environ.get("CC") or "cc")


def compile_c(cc: str, src: str, lib: Path, sums: Path) -> str | None:
    """Compile ``src`` into the shared library ``lib`` (atomically; its
    SHA-256 is written to ``sums`` first, so that another process that finds
    the library finds its checksum too); the compiler's complaint when it
    fails.  ``-O2`` (``-O0`` above :data:`C_OPT_LIMIT` characters) without
    ``-ffast-math``: IEEE arithmetic as in the Numba functions
    (``error_model='numpy'``), so that the loops' checks for non-finite
    values see what happened."""
    with tempfile.TemporaryDirectory(prefix="servodae-cc-") as d:
        c_file = Path(d) / (lib.stem + ".c")
        c_file.write_text(src)
        try:
            with atomic_path(lib) as tmp:
                opt = "-O2" if len(src) <= C_OPT_LIMIT else "-O0"
                res = subprocess.run([cc, opt, *C_FLAGS, "-o", str(tmp), str(c_file), "-lm"], capture_output=True, text=True, timeout=600)
                if res.returncode != 0:
                    raise RuntimeError((res.stderr or res.stdout).strip().splitlines()[-1:] or ["failed"])
                write_text(sums, hashlib.sha256(tmp.read_bytes()).hexdigest() + "\n")
        except (OSError, RuntimeError, subprocess.SubprocessError) as e:
            return " ".join(str(e).split())[:300]
    return None


def load_library(src: str, lib: Path, what: str, stacklevel: int = 4):
    """``(library, None)``: the shared library ``lib`` of the C source
    ``src``, built when missing or damaged (its SHA-256, kept in
    ``<lib>.sha256``, does not match: one :class:`CacheWarning`), loaded;
    ``(None, why)`` without a compiler or when the build or the load fails."""
    import ctypes

    cc = c_compiler()
    if cc is None:
        return None, "no C compiler (or SERVODAE_KERNELS=numba)"
    sums = lib.with_suffix(lib.suffix + ".sha256")
    with CC_LOCK:
        if lib.exists():
            ok = sums.exists() and sums.read_text().strip() == hashlib.sha256(lib.read_bytes()).hexdigest()
            if not ok:
                warnings.warn(f"{what} {lib} is damaged (its SHA-256 does not match); it is compiled again", CacheWarning, stacklevel=stacklevel)
                lib.unlink(missing_ok=True)
        if not lib.exists():
            error = compile_c(cc, src, lib, sums)
            if error is not None:
                return None, f"{lib.name}: {error}"
        try:
            return ctypes.CDLL(str(lib)), None
        except OSError as e:  # e.g. a library of another architecture in a shared cache
            return None, f"{lib.name}: {e}"
