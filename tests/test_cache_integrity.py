"""The kernel cache knows its entries by their keys, and a cache that cannot
be written is a warning, not a failure (issue 22, item 11).

* Entries were sealed with their own content only: two kernel modules of
  one size swapped (or a library swapped with another) gave each other's
  numbers.  The seal now holds the file name (the key) too, and a library
  carries its own name and source hash (``servodae_library_id``).
* A garbage library with a matching checksum was never built again: every
  run fell back to the Numba kernels, silently (now they are used, on the
  C loops, with one warning).
* A full disk, or a directory that became read-only, under the cache made
  every solve fail with "No space left on device" and no path: the cache
  moves to a private temporary directory with one warning naming it and
  ``SERVODAE_CACHE``.

The damaged caches are tried in fresh interpreters (a process loads a
module and a library once), on two one-equation DAEs of the same size.
"""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from servodae import DAE, Equation, cachedir, derivative, io, symbol
from servodae.codegen import cbuild, kernels

SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from servodae import DAE, Equation, derivative, symbol
    from servodae.codegen.kernels import compile_dae

    x, u, g = symbol("x"), symbol("u"), symbol("g")
    for a in A:  # x'' = a u, x = g: the same sizes for every a
        dae = DAE(f"pushed mass {a}", (x,), (u,), [Equation("(a)", derivative(x, 2) - a * u), Equation("(b)", x - a * g)],
                  3, roles={u: "control"}, inputs=(g,))
        k = compile_dae(dae)
        r, Jy, Jyp = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 2))
        k.module._resjac(np.array([0.5, 1.0, 2.0]), np.array([1.0, 2.0]), np.array([0.25]), np.zeros(0), r, Jy, Jyp)
        print(a, k.module._KERNELS, r.tolist(), Jy[1, 2])
    """
)


def _expected(a: int) -> str:
    # x' - x_dot = 0, x_dot' - a u = 2 - 2a, x - a g = 0.5 - a/4; d/du of (a) is -a
    return f"{a} C {[0.0, 2.0 - 2.0 * a, 0.5 - 0.25 * a]} {-float(a)}"


def _run(cache: Path, *a: int) -> subprocess.CompletedProcess:
    env = dict(os.environ, SERVODAE_CACHE=str(cache), SERVODAE_LOOPS_CACHE=str(cache / "loops"), SERVODAE_KERNELS="c")
    return subprocess.run([sys.executable, "-W", "always::RuntimeWarning", "-c", f"A = {list(a)}\n" + SCRIPT], capture_output=True, text=True, env=env, timeout=300)


@pytest.fixture(scope="module")
def seeded(tmp_path_factory) -> Path:
    """A cache holding the kernels of a = 2 and a = 3 with their C twins."""
    if kernels.c_compiler() is None:
        pytest.skip("no C compiler")
    cache = tmp_path_factory.mktemp("seeded")
    res = _run(cache, 2, 3)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split("\n")[:2] == [_expected(2), _expected(3)], res.stdout
    assert "CacheWarning" not in res.stderr, res.stderr
    assert len(list(cache.glob("k_*.py"))) == len(list(cache.glob("k_*.so"))) == 2
    return cache


def _entries(cache: Path) -> dict[int, str]:
    """The key of each a's kernels, by the module's first line."""
    out = {}
    for p in cache.glob("k_*.py"):
        a = int(p.read_text().splitlines()[0].rsplit(" ", 1)[1])
        out[a] = p.stem
    return out


def _swap(p: Path, q: Path) -> None:
    tmp = p.with_name("swap.tmp")
    p.rename(tmp)
    q.rename(p)
    tmp.rename(q)


@pytest.mark.parametrize("what", [("py", "so", "so.sha256"), ("so", "so.sha256")], ids=["whole entries", "libraries"])
def test_swapped_entries_are_made_again_with_one_warning(seeded, tmp_path, what):
    cache = tmp_path / "cache"
    shutil.copytree(seeded, cache)
    e = _entries(cache)
    for suffix in what:
        _swap(cache / f"{e[2]}.{suffix}", cache / f"{e[3]}.{suffix}")
    first = _run(cache, 2)
    assert first.returncode == 0, first.stderr
    assert first.stdout.strip() == _expected(2)  # not a = 3's numbers
    assert first.stderr.count("CacheWarning") == 1, first.stderr
    assert ("swapped" in first.stderr) and e[2] in first.stderr, first.stderr
    again = _run(cache, 2)
    assert again.returncode == 0 and again.stdout.strip() == _expected(2) and "CacheWarning" not in again.stderr, again.stderr


def _garbage_with_checksum(lib: Path, data: bytes) -> None:
    lib.write_bytes(data)
    lib.with_suffix(".so.sha256").write_text(hashlib.sha256(data).hexdigest() + "\n")


@pytest.mark.parametrize("named", [False, True], ids=["garbage", "garbage that names itself"])
def test_a_garbage_library_with_a_matching_checksum_is_compiled_again(seeded, tmp_path, named):
    cache = tmp_path / "cache"
    shutil.copytree(seeded, cache)
    lib = cache / f"{_entries(cache)[2]}.so"
    data = bytes(range(256)) * 8
    if named:  # passes the checks on the file, fails to load
        data += cbuild._identity(_c_source(cache / lib.with_suffix(".py").name), lib).encode() + b"\0"
    _garbage_with_checksum(lib, data)
    first = _run(cache, 2)
    assert first.returncode == 0, first.stderr
    assert first.stdout.strip() == _expected(2)  # the C kernels ("C"), not a silent fallback to Numba
    assert first.stderr.count("CacheWarning") == 1 and str(lib) in first.stderr, first.stderr
    assert ("does not load" in first.stderr) == named, first.stderr
    again = _run(cache, 2)
    assert again.returncode == 0 and again.stdout.strip() == _expected(2) and "CacheWarning" not in again.stderr, again.stderr


def _c_source(module: Path) -> str:
    ns: dict = {}
    exec(module.read_text().replace("from servodae.codegen.lazyjit import njit", "njit = lambda *a, **k: (lambda f: f)"), ns)
    return ns["C_SOURCE"]


def test_a_swapped_pickle_is_damaged(tmp_path):
    a, b = tmp_path / "sym_a.pkl", tmp_path / "sym_b.pkl"
    cachedir.write_pickle(a, [1, 2])
    cachedir.write_pickle(b, [3, 4])
    assert cachedir.read_pickle(a) == ([1, 2], None)
    _swap(a, b)
    value, why = cachedir.read_pickle(a)
    assert value is None and "swapped" in why


def test_a_text_entry_sealed_for_another_name_is_damaged(tmp_path):
    p = tmp_path / "k_one.py"
    p.write_text(cachedir.sealed("N = 3\n", "k_two.py"))
    assert "swapped" in cachedir.damage(p)
    p.write_text(cachedir.sealed("N = 3\n", "k_one.py"))
    assert cachedir.damage(p) is None


# -- a cache that cannot be written --------------------------------------------------------
@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """A new kernel cache (``tmp_path/cache``) and loop cache, looked up afresh."""
    monkeypatch.setattr(cachedir, "_CACHE_DIRS", {})
    monkeypatch.setattr(cachedir, "_FALLBACK", [], raising=False)
    monkeypatch.setattr(cachedir, "_MOVED", set(), raising=False)
    monkeypatch.setenv("SERVODAE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SERVODAE_LOOPS_CACHE", str(tmp_path / "loops"))
    monkeypatch.setenv("SERVODAE_KERNELS", "c")
    return tmp_path / "cache"


def _refuse_writes_under(monkeypatch, d: Path, code: int) -> None:
    """Every atomic write into ``d`` raises ``OSError(code)`` (the one writer, :func:`servodae.io.atomic_path`)."""
    real = io.atomic_path

    def atomic_path(path):
        if Path(path).resolve().parent == d.resolve():
            raise OSError(code, os.strerror(code), str(path))
        return real(path)

    monkeypatch.setattr(io, "atomic_path", atomic_path)
    monkeypatch.setattr(cbuild, "atomic_path", atomic_path)


def _pushed_mass(a: float) -> DAE:
    x, u, g = symbol("x"), symbol("u"), symbol("g")
    return DAE(f"pushed mass in a full cache {a}", (x,), (u,), [Equation("(a)", derivative(x, 2) - a * u), Equation("(b)", x - a * g)], 3, roles={u: "control"}, inputs=(g,))


def _check_solves(k, a: float) -> None:
    r, Jy, Jyp = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 2))
    k.module._resjac(np.array([0.5, 1.0, 2.0]), np.array([1.0, 2.0]), np.array([0.25]), np.zeros(0), r, Jy, Jyp)
    assert r.tolist() == [0.0, 2.0 - 2.0 * a, 0.5 - 0.25 * a]


def _one_cache_warning(rec, d: Path) -> str:
    cache = [w for w in rec if issubclass(w.category, cachedir.CacheWarning)]
    assert len(cache) == 1, [str(w.message) for w in cache]
    message = str(cache[0].message)
    assert str(d) in message and "SERVODAE_CACHE" in message, message
    return message


def test_a_full_disk_under_the_cache_falls_back_with_one_warning(fresh, monkeypatch):
    if kernels.c_compiler() is None:
        pytest.skip("no C compiler")
    d = kernels.cache_dir()  # probed and found writable, then the disk fills up
    assert d == fresh
    _refuse_writes_under(monkeypatch, d, errno.ENOSPC)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        k = kernels.compile_dae(_pushed_mass(5.0))
        k2 = kernels.compile_dae(_pushed_mass(7.0))  # the temporary cache from now on: no second warning
        late = cachedir.write_pickle(d / "sym_late.pkl", 1)  # a path taken before the move: no second warning either
    message = _one_cache_warning(rec, d)
    assert "is full" in message and "No space left on device" in message
    assert k.path.parent != d and k.path.parent == k2.path.parent == late.parent == kernels.cache_dir()
    assert k.module._KERNELS == "C"  # the library built in the temporary cache too
    _check_solves(k, 5.0)
    _check_solves(k2, 7.0)


def test_a_full_disk_for_the_library_alone_falls_back_with_one_warning(fresh, monkeypatch):
    """The module fits, its shared library does not (it is written after)."""
    if kernels.c_compiler() is None:
        pytest.skip("no C compiler")
    d = kernels.cache_dir()
    real = cbuild.atomic_path

    def atomic_path(path):
        if Path(path).suffix == ".so" and Path(path).parent == d:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path)

    monkeypatch.setattr(cbuild, "atomic_path", atomic_path)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        k = kernels.compile_dae(_pushed_mass(9.0))
    _one_cache_warning(rec, d)
    assert k.path.parent == d and k.module._KERNELS == "C"
    _check_solves(k, 9.0)


def test_a_directory_made_read_only_under_the_cache_falls_back_with_one_warning(fresh, monkeypatch):
    if kernels.c_compiler() is None:
        pytest.skip("no C compiler")
    d = kernels.cache_dir()
    if os.geteuid() == 0:  # root writes into a read-only directory: what the directory would do
        _refuse_writes_under(monkeypatch, d, errno.EACCES)
    else:
        d.chmod(0o555)
    try:
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            k = kernels.compile_dae(_pushed_mass(11.0))
    finally:
        d.chmod(0o755)
    message = _one_cache_warning(rec, d)
    assert "cannot be written" in message
    _check_solves(k, 11.0)


def test_a_pickle_in_a_full_cache_goes_into_the_temporary_one(fresh, monkeypatch):
    d = kernels.cache_dir()
    _refuse_writes_under(monkeypatch, d, errno.ENOSPC)
    with pytest.warns(cachedir.CacheWarning, match="SERVODAE_CACHE") as rec:
        written = cachedir.write_pickle(d / "sym_x.pkl", {"a": 1})
    assert len(rec) == 1 and written.parent == kernels.cache_dir() != d
    assert cachedir.read_pickle(written) == ({"a": 1}, None)


def test_numba_functions_are_kept_in_memory_when_their_cache_cannot_be_written(tmp_path, monkeypatch):
    """Numba raises the ``OSError`` of a full disk after compiling (the
    overload is kept): one warning naming the directory, then the function."""
    from servodae.codegen import loader

    monkeypatch.setattr(loader, "_NUMBA_UNWRITABLE", set())

    class Dispatcher:
        calls = 0

        def compile(self, sig):
            Dispatcher.calls += 1
            if Dispatcher.calls == 1:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp_path / "__pycache__" / "k_x.nbi"))

    with pytest.warns(cachedir.CacheWarning, match="SERVODAE_CACHE") as rec:
        loader._numba_compile(Dispatcher(), None, tmp_path / "k_x.py")
        loader._numba_compile(Dispatcher(), None, tmp_path / "k_x.py")  # quiet: one warning per directory
    assert len(rec) == 1 and str(tmp_path / "__pycache__") in str(rec[0].message)


def test_entries_of_an_earlier_servodae_are_made_again_quietly(tmp_path):
    p = tmp_path / "loops_x.py"
    text = "S = 3\n"
    p.write_text(text + "# end of servodae kernel module, sha256 " + hashlib.sha256(text.encode()).hexdigest() + "\n")
    assert cachedir.damage(p) == cachedir.STALE
    q = tmp_path / "plan_x.pkl"
    q.write_bytes(b"servodae pickle sha256 " + hashlib.sha256(b"x").hexdigest().encode() + b"\nx")
    assert cachedir.read_pickle(q) == (None, "missing")


def test_a_library_that_cannot_be_built_is_not_a_silent_fallback(fresh, monkeypatch):
    if kernels.c_compiler() is None:
        pytest.skip("no C compiler")
    from servodae.codegen import loader, runtime

    def fails(cc, src, stem):
        raise RuntimeError("k.c:1: error: the compiler is broken")

    runtime.loops()  # the loops are built: the kernels' library alone fails
    monkeypatch.setattr(cbuild, "_compiled", fails)
    monkeypatch.setattr(loader, "C_BUILD_ERROR", None)
    with pytest.warns(cachedir.CacheWarning, match="Numba kernels are used") as rec:
        k = kernels.compile_dae(_pushed_mass(13.0))
    assert len(rec) == 1 and "the compiler is broken" in str(rec[0].message) and str(k.path.with_suffix(".so")) in str(rec[0].message)
    assert k.module._KERNELS == "Numba"
    _check_solves(k, 13.0)


def test_a_full_loop_cache_names_its_own_variable(fresh, monkeypatch, tmp_path):
    d = kernels.loops_dir()
    assert d == tmp_path / "loops" != kernels.cache_dir()
    _refuse_writes_under(monkeypatch, d, errno.ENOSPC)
    with pytest.warns(cachedir.CacheWarning, match="SERVODAE_LOOPS_CACHE") as rec:
        written = cachedir.write_entry(d / "loops_x.py", lambda p: io.write_text(p, "S = 3\n"))
    assert len(rec) == 1 and str(d) in str(rec[0].message)
    assert written.parent == kernels.loops_dir() != d and kernels.cache_dir() == fresh  # the kernels' cache stays
