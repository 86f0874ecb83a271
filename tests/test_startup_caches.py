"""What keeps a second process from redoing SymPy work: lambdified
functions and stored derivations in the cache directory, each healed when
damaged; the serial and threaded jet kernels; the blitted animation."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import servodae
from servodae import cachedir
from servodae.symbolic import lambdify as L
from servodae.symbolic import symbol


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """An empty cache directory for this test (and a fresh in-process memo)."""
    monkeypatch.setenv("SERVODAE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(cachedir, "_CACHE_DIRS", {})
    L._compiled.cache_clear()
    yield tmp_path / "cache"
    L._compiled.cache_clear()


def _matrix():
    x, y, k = symbol("x"), symbol("y"), symbol("k")
    mat = sp.ImmutableMatrix([[sp.sin(x) * sp.sqrt(y) + sp.sin(x) ** 2, sp.Max(x, y)], [k * sp.atan2(x, y), sp.Abs(x - y) / k]])
    return (x, y, k), mat


def _expected(x, y, k):
    return np.array([[np.sin(x) * np.sqrt(y) + np.sin(x) ** 2, max(x, y)], [k * np.arctan2(x, y), abs(x - y) / k]])


def test_a_lambdified_function_is_kept_and_loaded_without_sympy_printing(cache, monkeypatch):
    args, mat = _matrix()
    f = L.matrix_function(args, mat)
    assert f(0.3, 2.0, 3.0) == pytest.approx(_expected(0.3, 2.0, 3.0), rel=1e-15)
    files = list(cache.glob("lam_*.py"))
    assert len(files) == 1 and "_lambdifygenerated" in files[0].read_text()
    L._compiled.cache_clear()

    def refuse(*a, **k):
        raise AssertionError("lambdify called although the function is cached")

    monkeypatch.setattr(sp, "lambdify", refuse)
    g = L.matrix_function(args, mat)
    pts = (np.array([0.3, -1.2, 2.0]), np.array([2.0, 0.5, 4.0]), 3.0)
    assert np.array_equal(g(*pts), f(*pts))
    assert g(*pts).shape == (3, 2, 2)


def test_other_assumptions_are_another_entry(cache):
    x = sp.Symbol("x")  # not real: a different symbol than servodae's x
    L.matrix_function([x], sp.Matrix([[x**2]]))
    L.matrix_function([symbol("x")], sp.Matrix([[symbol("x") ** 2]]))
    assert len(list(cache.glob("lam_*.py"))) == 2


def test_a_damaged_lambdified_function_is_made_again_with_one_warning(cache):
    args, mat = _matrix()
    L.matrix_function(args, mat)
    (path,) = cache.glob("lam_*.py")
    path.write_text(path.read_text().replace("sin", "cos"))  # edited: the seal no longer matches
    L._compiled.cache_clear()
    with pytest.warns(cachedir.CacheWarning, match="SHA-256") as rec:
        f = L.matrix_function(args, mat)
    assert len(rec) == 1 and str(path) in str(rec[0].message)
    assert f(0.3, 2.0, 3.0) == pytest.approx(_expected(0.3, 2.0, 3.0), rel=1e-15)
    L._compiled.cache_clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # healed: no second warning
        L.matrix_function(args, mat)


def test_a_function_that_needs_more_than_numpy_is_not_kept(cache):
    x = symbol("x")
    f = L.matrix_function([x], sp.Matrix([[sp.Function("w")(x)]]))  # an undefined function: lambdify's own namespace
    assert callable(f) and not list(cache.glob("lam_*.py"))


# -- stored derivations -------------------------------------------------------------------
def _forms_text(forms) -> list:
    return [(d.name, d.index, [sp.srepr(e.expr) for e in d.equations], [s.name for s in d.variables]) for d in forms]


def test_servo_forms_are_stored_and_loaded_in_a_fresh_process(tmp_path):
    """The exact inverse of the three-mass chain uses reference derivatives up
    to order 6, which a fresh process knows only from the stored jet registry."""
    script = textwrap.dedent(
        """
        import sys
        import servodae
        from servodae.reductions import servo as S
        if sys.argv[1] == "load":
            S._rounds = None  # deriving again would fail
        forms = S.servo_forms(servodae.models.chain(3))
        print([(f.index, f.gamma_order) for f in forms])
        print(sorted(str(e.expr) for f in forms for e in f.equations))
        """
    )
    env = dict(os.environ, SERVODAE_CACHE=str(tmp_path / "cache"))
    first = subprocess.run([sys.executable, "-c", script, "build"], capture_output=True, text=True, env=env, timeout=300)
    assert first.returncode == 0, first.stderr
    assert list((tmp_path / "cache").glob("sym_*.pkl"))
    again = subprocess.run([sys.executable, "-c", script, "load"], capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 0, again.stderr
    assert again.stdout == first.stdout
    assert first.stdout.splitlines()[0] == "[(7, 4), (5, 4), (3, 4), (1, 6)]"  # the exact inverse: up to y^(6)


def test_a_loaded_derivation_equals_the_derived_one_and_a_damaged_one_is_derived_again(cache, monkeypatch):
    from servodae.reductions import servo as S

    built = S.servo_forms(servodae.models.chain(2))
    (path,) = cache.glob("sym_*.pkl")
    fresh = servodae.models.chain(2)
    real = S._rounds
    monkeypatch.setattr(S, "_rounds", None)
    loaded = S.servo_forms(fresh)
    assert _forms_text(loaded) == _forms_text(built)
    assert all(d.problem is fresh for d in loaded)
    path.write_bytes(path.read_bytes()[:-10])  # truncated
    monkeypatch.setattr(S, "_rounds", real)
    with pytest.warns(cachedir.CacheWarning, match="derived again"):
        again = S.servo_forms(servodae.models.chain(2))
    assert _forms_text(again) == _forms_text(built)


def test_other_parameter_values_are_another_entry(cache):
    from servodae.reductions import servo_forms

    chain = servodae.models.chain(2)
    servo_forms(chain)
    servo_forms(chain.with_params(k=2 * chain.params[symbol("k")]))
    assert len(list(cache.glob("sym_*.pkl"))) == 2


# -- jets ------------------------------------------------------------------------------
def test_serial_and_threaded_jets_agree_bit_for_bit():
    from servodae.trajectories import polynomial as P

    ref = servodae.models.planar().reference
    t = np.linspace(ref.t0, ref.tf, 2 * P.PARALLEL_MIN + 7)
    whole = ref.jets(t, 4)  # threads
    pieces = np.vstack([ref.jets(t[i : i + 100], 4) for i in range(0, t.size, 100)])  # one thread
    assert np.array_equal(whole, pieces)


# -- animation -------------------------------------------------------------------------
def test_the_blitted_animation_matches_a_full_redraw_of_every_frame(tmp_path, monkeypatch):
    from PIL import Image, ImageSequence

    from servodae.report import plotting as P

    crane = servodae.models.planar()
    ref = crane.reference
    fine = servodae.flat_solution(crane, np.linspace(ref.t0, ref.tf, 301)).reference()
    P.animate(fine, crane, tmp_path / "blit.gif", fps=15, max_frames=5)

    def full_redraw(fig, update, nframes, dpi):
        fig.set_dpi(dpi)
        frames = []
        for i in range(nframes):
            update(i)
            fig.canvas.draw()
            frames.append(Image.fromarray(np.ascontiguousarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])))
        return frames

    monkeypatch.setattr(P, "_blitted_frames", full_redraw)
    P.animate(fine, crane, tmp_path / "full.gif", fps=15, max_frames=5)
    frames = {k: [np.asarray(f.convert("RGB"), dtype=int) for f in ImageSequence.Iterator(Image.open(tmp_path / f"{k}.gif"))] for k in ("blit", "full")}
    assert len(frames["blit"]) == len(frames["full"]) == 5
    assert np.abs(frames["blit"][0] - frames["blit"][-1]).max() > 100  # the crane moves
    for a, b in zip(frames["blit"], frames["full"]):
        differ = np.any(np.abs(a - b) > 24, axis=-1)
        assert differ.mean() < 0.002, differ.mean()


# -- the report's worker process ------------------------------------------------------------
def test_a_beyond_case_in_the_worker_process_equals_the_one_in_process(tmp_path, monkeypatch):
    from servodae.report import beyond, html

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    monkeypatch.delenv("SERVODAE_WORKERS", raising=False)
    pool = html._worker_pool(quick=False)
    assert pool is not None
    for sub in ("a", "b"):
        for d in ("fig", "csv"):
            (tmp_path / sub / d).mkdir(parents=True)
    try:
        there = pool.submit(beyond.run_named, "chain2", str(tmp_path / "a")).result(timeout=600)
    finally:
        pool.shutdown()
    here = beyond.run_named("chain2", str(tmp_path / "b"))
    assert there["table"] == here["table"] and there["check"] == here["check"] and there["intro"] == here["intro"]
    assert sorted(p.name for p in (tmp_path / "a" / "csv").iterdir()) == sorted(p.name for p in (tmp_path / "b" / "csv").iterdir())
    monkeypatch.setenv("SERVODAE_WORKERS", "0")
    assert html._worker_pool(quick=False) is None
    assert html._worker_pool(quick=True) is None


# -- the jet registry ------------------------------------------------------------------------
def test_a_pickled_crane_derives_the_same_flat_form_in_a_fresh_process(tmp_path):
    """A worker process (Dask, the report's) receives the problem pickled,
    with its reference symbols but without the registry that says x_d_ddot
    is a derivative: read from the names, the derivation there is the same."""
    import pickle

    from servodae.reductions import flat_form

    crane = servodae.models.planar()
    _ = crane.gamma_symbols  # the cached jets travel with the pickle
    (tmp_path / "crane.pkl").write_bytes(pickle.dumps(crane))
    here = [sp.srepr(e.expr) for e in flat_form(crane).equations]
    script = textwrap.dedent(
        f"""
        import pickle, sympy as sp
        from servodae.reductions import flat_form
        crane = pickle.loads(open({str(tmp_path / "crane.pkl")!r}, "rb").read())
        print(repr([sp.srepr(e.expr) for e in flat_form(crane).equations]))
        """
    )
    env = dict(os.environ, SERVODAE_CACHE=str(tmp_path / "cache"))
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == repr(here)


def test_a_derivative_is_known_by_its_name(monkeypatch):
    from servodae.symbolic import jets

    monkeypatch.setattr(jets, "_REGISTRY", {})
    x = symbol("x_d")
    assert jets.diff_t(symbol("x_d_ddot") * symbol("x_d_dot"), [x]) == symbol("x_d_d3") * symbol("x_d_dot") + symbol("x_d_ddot") ** 2
    assert (jets.base_of(symbol("z_d_d4")), jets.order_of(symbol("z_d_d4"))) == (symbol("z_d"), 4)
    assert jets.order_of(symbol("x_d")) == 0 and jets.order_of(symbol("s_hat")) == 0 and jets.order_of(symbol("a_d1")) == 0


def test_a_comparison_figure_drawn_by_the_worker_equals_the_one_drawn_here(tmp_path, monkeypatch):
    from PIL import Image

    from servodae.report import html
    from servodae.report import plotting as P

    crane = servodae.models.planar()
    sol = servodae.solve(crane, "be-redundant", dt=0.1)
    ref = crane.reference
    fine = servodae.flat_solution(crane, np.linspace(ref.t0, ref.tf, 201)).reference()
    num = {k: sol[k] for k in sol.columns()}
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    monkeypatch.delenv("SERVODAE_WORKERS", raising=False)
    pool = html._worker_pool(quick=False)
    try:
        pool.submit(html.plot_comparison_named, "planar", num, fine, tmp_path / "there.png", title="t").result(timeout=600)
    finally:
        pool.shutdown()
    P.plot_comparison(sol, fine, crane, tmp_path / "here.png", title="t")
    a, b = (np.asarray(Image.open(tmp_path / f"{k}.png").convert("RGB")) for k in ("there", "here"))
    assert a.shape == b.shape and np.array_equal(a, b)


def test_the_worker_gets_one_case_at_a_time_and_the_rest_are_run_here(tmp_path, monkeypatch):
    """The report's worker is handed the longest case; a case not handed over
    yet is run by the main process when it gets there, without waiting for
    the worker; the worker gets the next case only when its last is done."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from servodae.report import beyond, html

    ran = []
    release = threading.Event()
    result = {"intro": "", "figures": [], "table": [{"dts": [0.1], "method": "m", "errors": [1.0], "order": 1.0}], "check": 0.0}

    def run_named(name, root):  # the worker
        if name == longest.name:
            assert release.wait(30)
        ran.append(("worker", name))
        return result

    def run_case(case, root):  # the main process
        ran.append(("here", case.name))
        return result

    monkeypatch.setattr(beyond, "run_named", run_named)
    monkeypatch.setattr(beyond, "run_case", run_case)
    longest = max(beyond.CASES, key=lambda c: c.seconds)
    shortest = min(beyond.CASES, key=lambda c: c.seconds)
    builder = html._Builder(tmp_path, False, None)
    with ThreadPoolExecutor(1) as pool:
        builder.start_beyond(pool)
        assert set(builder._beyond_futures) == {longest.name}  # one case handed over, the rest pending
        builder.beyond(shortest, html.Section("s"), beyond)  # not handed over: run here at once
        assert ran == [("here", shortest.name)]
        release.set()
        builder.beyond(longest, html.Section("l"), beyond)  # the worker's: waited for
        for case in beyond.CASES:
            if case.name not in (shortest.name, longest.name):
                builder.beyond(case, html.Section("x"), beyond)
    assert ran[:2] == [("here", shortest.name), ("worker", longest.name)]
    assert sorted(name for _, name in ran) == sorted(c.name for c in beyond.CASES)  # each case once


def test_a_figure_laid_out_once_is_drawn_once_and_gives_the_same_png(tmp_path, monkeypatch):
    """``plotting.tight_layout``: savefig draws the figure once (not a
    second, non-rendering pass for the placeholder layout engine that
    ``Figure.tight_layout`` leaves), and the PNG is the same byte for byte."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    from servodae.report.plotting import tight_layout

    draws = []
    original = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, renderer: (draws.append(1), original(self, renderer))[1])
    out = {}
    for how in ("matplotlib", "servodae"):
        fig, axes = plt.subplots(2, 2, figsize=(6, 4))
        for k, ax in enumerate(axes.flat):
            ax.semilogy(np.arange(1, 50), np.arange(1, 50) ** (k + 1.0), label=f"k = {k}")
            ax.set_xlabel("dt [s]")
            ax.set_ylabel("relative max error")
            ax.legend()
        fig.suptitle("one figure, two layouts")
        fig.tight_layout() if how == "matplotlib" else tight_layout(fig)
        draws.clear()
        fig.savefig(tmp_path / f"{how}.png", dpi=80)
        plt.close(fig)
        out[how] = len(draws)
    assert out["servodae"] == 1 and out["matplotlib"] >= 1
    assert (tmp_path / "matplotlib.png").read_bytes() == (tmp_path / "servodae.png").read_bytes()


@pytest.mark.parametrize("nrows", [1, 2, 3])
def test_one_layout_pass_below_a_band_places_the_panels_where_two_do(nrows):
    """``plotting._below`` (one tight-layout pass, then the top lowered by
    the band with the gaps kept in inches) against matplotlib's
    ``tight_layout(rect=...)`` (two passes) on comparison-like panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from servodae.report.plotting import _below

    pars = []
    for how in ("rect", "below"):
        fig, axes = plt.subplots(nrows, 3, figsize=(10.8, 2.55 * nrows + 0.7), squeeze=False)
        for k, ax in enumerate(axes.flat):
            ax.plot(np.linspace(0, 20, 201), (k + 1) * 10.0 ** k * np.sin(np.linspace(0, 20, 201)))
            ax.set_xlabel("t [s]")
            ax.set_ylabel(f"q{k} [N m]")
        head = 0.62 / fig.get_figheight()
        fig.suptitle("title", x=0.01, ha="left")
        if how == "rect":
            fig.tight_layout(rect=(0, 0, 1, 1 - head))
        else:
            _below(fig, head, nrows)
        sp_ = fig.subplotpars
        pars.append(np.array([sp_.left, sp_.right, sp_.bottom, sp_.top, sp_.wspace, sp_.hspace if nrows > 1 else 0.0]))
        plt.close(fig)
    np.testing.assert_allclose(pars[1], pars[0], atol=2e-3)
