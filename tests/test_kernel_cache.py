"""The kernel cache heals itself (issue 12, item 8).

A truncated or emptied generated module, garbled Numba cache files or an
unwritable cache directory gave a traceback on every run.  Now a damaged
entry is rebuilt with one :class:`~servodae.codegen.kernels.CacheWarning`,
and the next run is quiet; an unwritable directory is replaced by a private
temporary one, with a warning naming it and ``SERVODAE_CACHE``.

The damaged caches are tried in fresh interpreters (Numba reads its files
once per process), on a one-equation DAE whose kernel compiles in a second.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from servodae import cachedir
from servodae.codegen import kernels

SCRIPT = textwrap.dedent(
    """
    import numpy as np
    from servodae import DAE, Equation, derivative, symbol
    from servodae.codegen.kernels import compile_dae

    x, u, g, g2 = symbol("x"), symbol("u"), symbol("g"), symbol("g2")
    dae = DAE("pushed mass", (x,), (u,), [Equation("(a)", derivative(x, 2) - u), Equation("(b)", x - g)],
              3, roles={u: "control"}, inputs=(g, g2))
    k = compile_dae(dae)
    r, Jy, Jyp = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 2))
    k.module._resjac(np.array([0.5, 1.0, 2.0]), np.array([1.0, 2.0]), np.array([0.25, 0.0]), np.zeros(0), r, Jy, Jyp)
    print(r.tolist())
    if LOOP:  # the loops of runtime.c (the machine's runtime_<sha>.so): two backward Euler steps
        Y, info, finfo, st = np.empty((2, 3)), np.zeros(4, dtype=np.int64), np.zeros(2), np.zeros(3, dtype=np.int64)
        gam = np.array([[0.01, 0.0], [0.04, 0.0]])  # x = t^2 at t = 0.1, 0.2
        k.module.bdf_run(np.array([1.0, -1.0]), 0.1, np.array([[0.0, 0.0, 0.0]] * 2), gam, np.zeros(0), 1e-10, 25, Y, info, finfo, st)
        print(info[0], Y[:, 0].round(12).tolist())
    import sys  # with the C kernels Numba is never imported
    assert ("numba" in sys.modules) == (k.module._KERNELS == "Numba"), (k.module._KERNELS, "numba" in sys.modules)
    """
)
#: The residual of the pushed mass at that point: x' - x_dot, x_dot' - u, x - g.
RESIDUAL = "[0.0, 0.0, 0.25]"
#: Backward Euler on it follows the reference x = g exactly.
STEPPED = RESIDUAL + "\n0 [0.01, 0.04]"


def _run(cache: Path, loop: bool = True, loops: Path | None = None, backend: str = "numba") -> subprocess.CompletedProcess:
    # the loops beside the kernels (unless told), so that their damage is tested with the kernels';
    # the Numba kernels by default (their cache files are what is damaged), the C twin with backend="c"
    env = dict(os.environ, SERVODAE_CACHE=str(cache), SERVODAE_LOOPS_CACHE=str(loops or cache), SERVODAE_KERNELS=backend)
    script = f"LOOP = {loop}\n" + SCRIPT
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)


@pytest.fixture(scope="module")
def seeded(tmp_path_factory) -> Path:
    """A cache holding the pushed mass's module, its Numba files and the loops' library."""
    cache = tmp_path_factory.mktemp("seeded")
    res = _run(cache)
    assert res.returncode == 0 and res.stdout.strip() == STEPPED, res.stderr
    assert "CacheWarning" not in res.stderr
    assert list(cache.glob("k_*.py")) and list((cache / "__pycache__").glob("k_*.nbc"))
    assert list(cache.glob("runtime_*.so")) and not list(cache.glob("loops_*"))
    return cache


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _garble(path: Path) -> None:
    path.write_bytes(bytes(range(256))[::-1] * 3)


DAMAGE = {
    "truncated module": ("k_*.py", _truncate, "truncated"),
    "empty module": ("k_*.py", lambda p: p.write_bytes(b""), "empty"),
    "edited module": ("k_*.py", lambda p: p.write_text(p.read_text().replace("N = 3", "N = 4")), "SHA-256"),
    "garbled Numba index": ("__pycache__/k_*.nbi", _garble, "Numba cache"),
    "truncated Numba data": ("__pycache__/k_*.nbc", _truncate, "Numba cache"),
}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_a_damaged_entry_is_rebuilt_with_one_notice(seeded, tmp_path, case):
    pattern, damage, word = DAMAGE[case]
    cache = tmp_path / "cache"
    shutil.copytree(seeded, cache)
    targets = sorted(cache.glob(pattern))
    assert targets
    for path in targets:
        damage(path)
    first = _run(cache)
    assert first.returncode == 0, first.stderr
    assert first.stdout.strip() == STEPPED
    assert first.stderr.count("CacheWarning") == 1, first.stderr
    assert word in first.stderr and str(cache) in first.stderr
    again = _run(cache)  # healed: no notice, no traceback
    assert again.returncode == 0 and again.stdout.strip() == STEPPED, again.stderr
    assert "CacheWarning" not in again.stderr and "Traceback" not in again.stderr


@pytest.fixture(scope="module")
def seeded_c(tmp_path_factory) -> Path:
    """A cache holding the pushed mass's module with its C twin compiled."""
    if kernels.c_compiler() is None:
        pytest.skip("no C compiler: the kernels are Numba's")
    cache = tmp_path_factory.mktemp("seeded_c")
    res = _run(cache, backend="c")
    assert res.returncode == 0 and res.stdout.strip() == STEPPED, res.stderr
    assert list(cache.glob("k_*.so")) and list(cache.glob("k_*.so.sha256"))
    assert not list((cache / "__pycache__").glob("k_*.nbc"))  # no Numba kernel compiled
    assert list(cache.glob("runtime_*.so")) and list(cache.glob("runtime_*.so.sha256"))  # the loops
    return cache


C_DAMAGE = {
    "truncated library": ("k_*.so", _truncate),
    "garbled library": ("k_*.so", _garble),
    "emptied checksum": ("k_*.so.sha256", lambda p: p.write_text("")),
    "truncated loop library": ("runtime_*.so", _truncate),
    "garbled loop library": ("runtime_*.so", _garble),
}


@pytest.mark.parametrize("case", list(C_DAMAGE))
def test_a_damaged_kernel_library_is_compiled_again_with_one_notice(seeded_c, tmp_path, case):
    pattern, damage = C_DAMAGE[case]
    cache = tmp_path / "cache"
    shutil.copytree(seeded_c, cache)
    for path in cache.glob(pattern):
        damage(path)
    first = _run(cache, backend="c")
    assert first.returncode == 0 and first.stdout.strip() == STEPPED, first.stderr
    assert first.stderr.count("CacheWarning") == 1 and "SHA-256" in first.stderr, first.stderr
    again = _run(cache, backend="c")
    assert again.returncode == 0 and again.stdout.strip() == STEPPED and "CacheWarning" not in again.stderr, again.stderr


def test_the_c_twin_and_the_numba_kernels_agree(seeded_c, seeded):
    assert _run(seeded_c, backend="c").stdout == _run(seeded, backend="numba").stdout


def test_two_models_share_one_compiled_loop(seeded, tmp_path):
    """The loops are compiled once per cache, not once per model: a second
    DAE's backward Euler adds its kernels and no loop library."""
    cache = tmp_path / "cache"
    shutil.copytree(seeded, cache)
    before = {p.name: p.read_bytes() for p in cache.glob("runtime_*")}
    other = SCRIPT.replace('"pushed mass"', '"pushed mass, another model"')
    env = dict(os.environ, SERVODAE_CACHE=str(cache), SERVODAE_LOOPS_CACHE=str(cache), SERVODAE_KERNELS="numba")
    res = subprocess.run([sys.executable, "-c", "LOOP = True\n" + other], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0 and res.stdout.strip() == STEPPED, res.stderr
    assert len(list(cache.glob("k_*.py"))) == 2
    assert {p.name: p.read_bytes() for p in cache.glob("runtime_*")} == before


def test_a_new_kernel_cache_finds_the_loops_of_the_machine_compiled(seeded, tmp_path):
    """The loops are compiled once per machine: a second, empty kernel cache
    gets the model's kernels and no loop library, and the loop library stays
    as it was."""
    loops = tmp_path / "loops"
    shutil.copytree(seeded, loops)
    for f in [*loops.glob("k_*"), *(loops / "__pycache__").glob("k_*")]:
        f.unlink()
    before = {p.name: p.read_bytes() for p in loops.glob("runtime_*")}
    assert before
    fresh = tmp_path / "fresh"
    res = _run(fresh, loops=loops)
    assert res.returncode == 0 and res.stdout.strip() == STEPPED, res.stderr
    assert list(fresh.glob("k_*.py")) and not list(fresh.glob("runtime_*"))
    assert {p.name: p.read_bytes() for p in loops.glob("runtime_*")} == before


# -- the cache directory ------------------------------------------------------------------
@pytest.fixture
def fresh_cache_dirs(monkeypatch):
    monkeypatch.setattr(cachedir, "_CACHE_DIRS", {})


def test_a_cache_that_cannot_be_created_falls_back_with_a_warning(tmp_path, monkeypatch, fresh_cache_dirs):
    blocker = tmp_path / "a file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("SERVODAE_CACHE", str(blocker / "cache"))
    with pytest.warns(kernels.CacheWarning, match="SERVODAE_CACHE") as rec:
        d = kernels.cache_dir()
    assert len(rec) == 1
    message = str(rec[0].message)
    assert str(blocker / "cache") in message and str(d) in message
    assert d.is_dir() and os.access(d, os.W_OK)
    assert kernels.cache_dir() == d  # one warning, one fallback per process


def test_an_unwritable_cache_falls_back_with_a_warning(tmp_path, monkeypatch, fresh_cache_dirs):
    import tempfile

    locked = tmp_path / "locked"
    locked.mkdir()
    real = tempfile.mkstemp

    def mkstemp(*args, dir=None, **kw):  # what a read-only directory does (the tests may run as root)
        if dir is not None and Path(dir) == locked:
            raise PermissionError(13, "Permission denied", str(Path(dir) / ".servodae-probe-x"))
        return real(*args, dir=dir, **kw)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    monkeypatch.setenv("SERVODAE_CACHE", str(locked))
    with pytest.warns(kernels.CacheWarning, match="is not writable") as rec:
        d = kernels.cache_dir()
    assert d != locked and str(locked) in str(rec[0].message) and "SERVODAE_CACHE" in str(rec[0].message)


def test_cli_with_an_unusable_cache_runs_and_says_so_in_one_line(tmp_path, monkeypatch, fresh_cache_dirs):
    from test_cli import run_here

    blocker = tmp_path / "a file"
    blocker.write_text("")
    monkeypatch.setenv("SERVODAE_CACHE", str(blocker / "cache"))
    res = run_here("solve", "planar", "--method", "flat", "--dt", "0.5")
    assert res.returncode == 0, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("servodae: warning: kernel cache"), res.stderr
    assert str(blocker / "cache") in lines[0] and "SERVODAE_CACHE" in lines[0]


# -- the formulation metadata beside the kernels (read by servodae.formulations) ----------
def _formulation(planar):
    from servodae.formulations import Formulation

    return Formulation(planar, form="flat")


def test_truncated_metadata_is_rebuilt(tmp_path, monkeypatch, fresh_cache_dirs, planar):
    monkeypatch.setenv("SERVODAE_CACHE", str(tmp_path))
    first = _formulation(planar)
    (meta,) = tmp_path.glob("m_*.json")
    meta.write_text(meta.read_text()[:20])
    again = _formulation(planar)
    assert again.kernels.key == first.kernels.key
    assert json.loads(meta.read_text())["kernel"] == first.kernels.key


@pytest.mark.parametrize("text", ["null", "[1, 2]"])
def test_metadata_of_another_shape_is_rebuilt(tmp_path, monkeypatch, fresh_cache_dirs, planar, text):
    monkeypatch.setenv("SERVODAE_CACHE", str(tmp_path))
    first = _formulation(planar)
    (meta,) = tmp_path.glob("m_*.json")
    meta.write_text(text)
    assert _formulation(planar).kernels.key == first.kernels.key
