"""Fuzz test of the command line (issue 12): random argument lists from the
documented options, with valid and malformed values.

Every run either succeeds (exit 0) or is refused with exit code 2 and one
line on stderr; no argument list gives a traceback.  The runs go through
:func:`servodae.cli.main` in this process (a traceback would propagate out
of it), in a scratch directory holding a file of the user's, so that a
default output such as ``report`` is refused rather than written.  The
valid values are cheap (coarse steps, few frames) so a few dozen cases take
seconds; the examples are fixed (derandomized).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from test_cli import run_here

#: Malformed values of each option (and of a number in general).
NUMBERS = ["abc", "", "nan", "inf", "-inf", "0", "-1", "1e-300", "1e308", "0x10", "1,2", " ", "-1e-3"]
BAD = {
    "--method": ["euler", "", "FLAT", "be", "flat,radau"],
    "--dt": ["0.07", "1e-7", "3", *NUMBERS],
    "--t-end": ["1e6", "-3", "0.25", "1e300", *NUMBERS],
    "--from": ["0,0", "1,2,3", "a,b", "", ",", "1e308,-4", "nan,1", "-1e308,-4", "0,-4,", "0;-4", "0,-0.001"],
    "--to": ["0,-9", "-2,2,-2", "x", "", "1e308,1e308", "inf,0", "0,0", "100,-4"],
    "--duration": ["0", "-1", "1e-300", "1e6", "abc", "inf", "1e-3", "0.3"],
    "--out": ["folder", "notes.txt/x.csv", "", "out.gif", "p.png", "-", "sub/../folder"],
    "--plot": ["p.txt", "-", "out.csv", "folder", "", "a.gif", "P.PNG"],
    "--forms": ["nonsense", ",", "", "flat,flat", "redundant, nonsense"],
    "--fps": ["0", "-1", "x", "1000", "1e3", "99999999999999999999"],
    "--frames": ["1", "0", "-4", "x", "100000", "2.5"],
}
#: Report directories that are refused (a report run would take a minute).
REPORTS = ["mine", "notes.txt", "folder", ".", "", "-", "notes.txt/report"]
MODELS = ["nosuch", "missing.py", "broken.py", "folder", "", "notes.txt", "sub/model.py", "planar.py", "-"]
JUNK = ["--nonsense", "-x", "extra", "--dt", "--", "-h=1", "--out", "--from"]


@st.composite
def valid_command_lines(draw) -> list[str]:
    """A cheap command that should succeed (coarse steps, few frames)."""
    command = draw(st.sampled_from(["solve", "solve", "solve", "analyze", "animate", "reproduce", "models"]))
    model = draw(st.sampled_from(["planar", "planar", "rotary"]))
    planar = model == "planar"
    maneuver = draw(st.sampled_from([[], [], ["--from", "1,-3", "--to", "2,-2", "--duration", "4"]])) if planar else []
    if command == "solve":
        argv = ["solve", model, "--method", draw(st.sampled_from(["flat", "flat", "be-redundant"])), "--dt", draw(st.sampled_from(["0.5", "0.25"]))]
        argv += draw(st.sampled_from([[], ["--out", "out.csv"], ["--out", "-"], ["--out", "sub/out.csv", "--plot", "p.png"]]))
        argv += draw(st.sampled_from([[], ["--t-end", "2"]])) + maneuver
        if planar and draw(st.integers(0, 3)) == 0:
            argv.append("--verify")
        return argv
    if command == "analyze":
        return ["analyze", "planar", "--forms", draw(st.sampled_from(["flat", "redundant"]))] + maneuver + draw(st.sampled_from([[], ["--latex"]]))
    if command == "animate":
        argv = ["animate", "planar", "--out", "a.gif", "--frames", draw(st.sampled_from(["2", "3"])), "--fps", draw(st.sampled_from(["2", "15"]))]
        return argv + draw(st.sampled_from([[], ["--method", "be-redundant", "--dt", "0.5"]])) + maneuver
    if command == "reproduce":  # every --out here holds, or is, a file of the user's: refused
        return ["reproduce", "--out", draw(st.sampled_from(REPORTS)), "--quick", "--no-progress"]
    return ["models"]


def _mutate(draw, argv: list[str]) -> list[str]:
    argv = list(argv)
    kind = draw(st.sampled_from(["value", "value", "value", "model", "drop", "junk", "repeat"]))
    options = [i for i, a in enumerate(argv) if a in BAD and i + 1 < len(argv)]
    if kind == "value" and options:
        i = draw(st.sampled_from(options))
        argv[i + 1] = draw(st.sampled_from(REPORTS if argv[0] == "reproduce" else BAD[argv[i]]))
    elif kind == "model" and len(argv) > 1 and not argv[1].startswith("-"):
        argv[1] = draw(st.sampled_from(MODELS))
    elif kind == "drop" and len(argv) > 1:
        del argv[draw(st.integers(1, len(argv) - 1))]
    elif kind == "repeat":
        option = draw(st.sampled_from(sorted(BAD)))
        bad = REPORTS if argv[0] == "reproduce" and option == "--out" else BAD[option]
        argv += [option, draw(st.sampled_from(bad))]
    else:
        argv.insert(draw(st.integers(1, len(argv))), draw(st.sampled_from(JUNK)))
    return argv


@st.composite
def command_lines(draw) -> list[str]:
    """A valid command with up to three mutations: a malformed value, an
    unknown model, a dropped or a stray argument, an option given twice."""
    argv = draw(valid_command_lines())
    for _ in range(draw(st.sampled_from([0, 1, 1, 1, 2, 3]))):
        argv = _mutate(draw, argv)
    return argv


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fuzz")
    (d / "notes.txt").write_text("a file of the user's\n")
    (d / "folder").mkdir()
    (d / "folder" / "data.txt").write_text("the user's data\n")
    (d / "mine").mkdir()
    (d / "mine" / "keep.txt").write_text("keep\n")
    (d / "broken.py").write_text("def problem(:\n")
    return d


#: FUZZ_N=400 FUZZ_RANDOM=1 for a longer hunt with fresh examples.
@settings(
    max_examples=int(os.environ.get("FUZZ_N", 60)),
    derandomize=not os.environ.get("FUZZ_RANDOM"),
    deadline=None,
    database=None,
    suppress_health_check=list(HealthCheck),
)
@given(argv=command_lines())
# the cases of issue 12 (a traceback, or warnings before the line, on 0.1.0)
@example(argv=["solve", "planar", "--t-end", "inf"])
@example(argv=["solve", "planar", "--t-end", "-inf"])
@example(argv=["solve", "planar", "--from", "1e308,-4", "--to", "-1e308,-4"])
@example(argv=["solve", "planar", "--method", "flat", "--duration", "1e-300"])
@example(argv=["solve", "planar", "--method", "flat", "--plot", "-"])
@example(argv=["solve", "planar", "--method", "flat", "--from", "0,0"])
def test_every_command_line_succeeds_or_is_refused_in_one_line(scratch, argv):
    with contextlib.chdir(scratch):
        res = run_here(*argv)
    assert res.returncode in (0, 2), (argv, res.returncode, res.stderr)
    assert "Traceback" not in res.stderr, (argv, res.stderr)
    if res.returncode == 2:
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1, (argv, res.stderr)
        assert lines[0].startswith("servodae"), (argv, lines)
    # nothing of the user's is ever touched
    assert (scratch / "notes.txt").read_text() == "a file of the user's\n"
    assert (scratch / "mine" / "keep.txt").read_text() == "keep\n"
    assert (scratch / "folder" / "data.txt").read_text() == "the user's data\n"
