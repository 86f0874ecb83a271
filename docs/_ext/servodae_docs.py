"""Sphinx directives that take their content from servodae itself.

* ``.. servodae-form:: MODEL FORM`` -- the equations of the reduced form
  ``FORM`` (a key of :data:`servodae.reductions.REDUCTIONS`) of the catalogue
  model ``MODEL``, as derived by servodae (``DAE.to_latex``), with its index
  and unknowns: the docs show what the code computes, not a retyped copy.
* ``.. servodae-methods::`` -- the table of method names
  (:data:`servodae.METHOD_SPECS`).
* ``.. servodae-figure:: NAME`` -- a figure generated at build time into
  ``_generated/NAME`` (``examples/ocp_planar.py --plot``), with the
  directive's content as caption.
* ``.. servodae-gallery::`` -- the figures of ``servodae reproduce --quick``
  with the report's captions; the report is generated once per build into
  ``_generated/report`` under the documentation's source folder.

For the doctest builder, the examples of the API docstrings run in the
namespace of their module, as ``pytest --doctest-modules`` runs them: each
docstring's doctest blocks become a doctest group named after the module,
set up with that module's globals.
"""

from __future__ import annotations

import html
import inspect
import re
import shutil
import sys
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive
from docutils.statemachine import StringList
from sphinx.util import logging

logger = logging.getLogger(__name__)

GENERATED = "_generated"


_ACCENTS = {1: r"\dot", 2: r"\ddot", 3: r"\dddot", 4: r"\ddddot"}


def _tex(sym) -> str:
    r"""A symbol in the paper's notation: ``s_ddot`` as ``\ddot{s}``, ``x_hat``
    as ``\hat{x}``, the reference ``x_d`` and its derivatives as ``\dot{x}_{d}``."""
    import sympy as sp

    from servodae.symbolic import base_of, order_of

    k, name, accent = order_of(sym), base_of(sym).name, None
    for mark in ("hat", "tilde"):
        if name.endswith("_" + mark):
            name, accent = name[: -len(mark) - 1], "\\" + mark
    head, _, sub = name.partition("_")
    head = sp.latex(sp.Symbol(head))
    if k:
        head = f"{_ACCENTS[k]}{{{head}}}" if k in _ACCENTS else f"{{{head}}}^{{({k})}}"
    if accent:
        head = f"{accent}{{{head}}}"
    return head + (f"_{{{sub.replace('_', ',')}}}" if sub else "")


def form_latex(dae) -> str:
    """The labelled equations of ``dae`` as an ``aligned`` block (like :meth:`DAE.to_latex`, in the paper's notation)."""
    import sympy as sp

    syms = set().union(*(e.expr.free_symbols for e in dae.equations))
    names = {s: _tex(s) for s in syms}
    rows = [rf"0 &= {sp.latex(e.expr, symbol_names=names)} && \text{{{e.name}}}" for e in dae.equations]
    return "\\begin{aligned}\n" + " \\\\\n".join(rows) + "\n\\end{aligned}"


class FormDirective(Directive):
    required_arguments = 2
    has_content = False

    def run(self):
        import servodae
        from servodae.reductions import REDUCTIONS

        model, form = self.arguments
        problem = servodae.models.get(model)
        reduction = REDUCTIONS[form]
        dae = reduction.build(problem)
        latex = form_latex(dae)
        unknowns = ", ".join(f"``{s.name}``" for s in dae.variables)
        text = [
            f"*{dae.name}* of the ``{model}`` crane, index {dae.index}, derived by servodae "
            f"(``servodae.reductions.REDUCTIONS[{form!r}].build(servodae.models.{model}())``); "
            f"unknowns of a step (``q, q_dot, z``): {unknowns}.  Dots are time derivatives, "
            "``x_d``, ``z_d`` the reference of the load.",
            "",
        ]
        if dae.dummies:
            text += ["Dummy variables: " + ", ".join(f"``{d.name}`` = ``{m.name}``" for d, m in dae.dummies.items()) + ".", ""]
        container = nodes.container()
        self.state.nested_parse(StringList(text), self.content_offset, container)
        container += nodes.math_block(latex, latex, nowrap=False, number=None)
        return [container]


class MethodsDirective(Directive):
    has_content = False

    def run(self):
        import servodae

        lines = [".. list-table::", "   :header-rows: 1", "   :widths: 15 12 10 63", "", "   * - method", "     - form", "     - integrator", "     - what"]
        for name, spec in servodae.METHOD_SPECS.items():
            lines += [f"   * - ``{name}``", f"     - ``{spec.form}``", f"     - ``{spec.integrator}``", f"     - {spec.description}"]
        container = nodes.container()
        self.state.nested_parse(StringList(lines), self.content_offset, container)
        return [container]


_FIGURE = re.compile(r"<figure><img src='([^']+)' alt='([^']+)'><figcaption><b>([^<]*)</b>\s*(.*?)<br>", re.DOTALL)


def build_report(app) -> None:
    """``servodae reproduce --quick`` into ``_generated/report`` (once per build)."""
    from servodae.report.html import reproduce

    if app.builder.name != "html":
        return  # the doctest builder runs code, it needs no figures
    out = Path(app.srcdir) / GENERATED / "report"
    if out.exists():
        shutil.rmtree(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    index, seconds = reproduce(out, quick=True, progress=False)
    logger.info(f"servodae reproduce --quick for the gallery: {seconds:.1f} s")
    # the time-optimal maneuver of the CasADi tutorial
    import contextlib
    import io
    import runpy

    example = Path(app.srcdir).parent / "examples" / "ocp_planar.py"
    with contextlib.redirect_stdout(io.StringIO()):
        runpy.run_path(str(example))["main"](["--plot", str(out.parent / "ocp_planar.png")])


class FigureDirective(Directive):
    required_arguments = 1
    has_content = True

    def run(self):
        env = self.state.document.settings.env
        if env.app.builder.name != "html":
            return []
        rel = Path(GENERATED) / self.arguments[0]
        env.note_dependency(str(Path(env.srcdir) / rel))
        fig = nodes.figure()
        fig += nodes.image(uri="/" + rel.as_posix(), alt=self.arguments[0], candidates={"*": rel.as_posix()})
        cap = nodes.caption()
        self.state.nested_parse(self.content, self.content_offset, cap)
        # a caption holds inline text: take the paragraph's children
        para = cap.children[0] if cap.children else None
        cap.children = list(para.children) if isinstance(para, nodes.paragraph) else cap.children
        fig += cap
        return [fig]


class GalleryDirective(Directive):
    has_content = False

    def run(self):
        env = self.state.document.settings.env
        report = Path(env.srcdir) / GENERATED / "report"
        if env.app.builder.name != "html":
            return []
        text = (report / "index.html").read_text(encoding="utf-8")
        figures = _FIGURE.findall(text)
        if not figures:
            raise self.error("the quick report has no figures")
        out = []
        for src, alt, title, caption in figures:
            fig = nodes.figure()
            rel = Path(GENERATED) / "report" / src
            uri = "/" + rel.as_posix()  # relative to the source folder
            env.note_dependency(str(report / src))
            fig += nodes.image(uri=uri, alt=alt, candidates={"*": rel.as_posix()})
            cap = nodes.caption()
            cap += nodes.strong(text=html.unescape(title) + " ")
            cap += nodes.Text(html.unescape(re.sub(r"<[^>]+>", "", caption)).strip())
            fig += cap
            out.append(fig)
        return out


def _module_of(name: str, obj) -> str | None:
    if inspect.ismodule(obj):
        return obj.__name__
    mod = getattr(obj, "__module__", None)
    if isinstance(mod, str) and mod in sys.modules:
        return mod
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in sys.modules:
            return ".".join(parts[:k])
    return None


def doctest_in_module(app, what, name, obj, options, lines) -> None:
    """Run a docstring's examples in its module's namespace (doctest builder only)."""
    if app.builder.name != "doctest" or not any(line.lstrip().startswith(">>>") for line in lines):
        return
    mod = _module_of(name, obj)
    if mod is None:
        return
    group = mod
    out, i = [], 0
    while i < len(lines):
        stripped = lines[i].lstrip()
        if stripped.startswith(">>>"):
            indent = lines[i][: len(lines[i]) - len(stripped)]
            block = []
            while i < len(lines) and lines[i].strip():
                block.append(lines[i][len(indent):])
                i += 1
            out += [f"{indent}.. doctest:: {group}", ""] + [f"{indent}   {b}" for b in block] + [""]
        else:
            out.append(lines[i])
            i += 1
    out += ["", f".. testsetup:: {group}", "", f"   import importlib as _il; globals().update(vars(_il.import_module({mod!r})))", ""]
    lines[:] = out


def setup(app):
    app.connect("autodoc-process-docstring", doctest_in_module)
    app.add_directive("servodae-form", FormDirective)
    app.add_directive("servodae-methods", MethodsDirective)
    app.add_directive("servodae-gallery", GalleryDirective)
    app.add_directive("servodae-figure", FigureDirective)
    app.connect("builder-inited", build_report)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
