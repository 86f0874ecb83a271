"""servodae.io: files written whole or not at all, and the one CSV format."""

from __future__ import annotations

import csv
import io
import os
import stat

import numpy as np
import pytest

from servodae.io import TEMP_MARK, atomic_directory, atomic_path, write_csv, write_text


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield 0o022
    os.umask(old)


# -- atomic_path ------------------------------------------------------------------------
def test_success_replaces_the_file_with_the_usual_mode(tmp_path, umask_022):
    target = tmp_path / "out.csv"
    target.write_text("old\n")
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.exists()
        assert tmp.name.startswith(".out" + TEMP_MARK) and tmp.name.endswith(".tmp.csv")
        tmp.write_text("new\n")
        assert target.read_text() == "old\n"  # nothing changes before the block ends
    assert target.read_text() == "new\n"
    assert _mode(target) == 0o644  # 0o666 less the umask, not mkstemp's 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_mode_follows_the_umask(tmp_path):
    old = os.umask(0o077)
    try:
        write_text(tmp_path / "private.txt", "x")
    finally:
        os.umask(old)
    assert _mode(tmp_path / "private.txt") == 0o600


@pytest.mark.parametrize("error", [ValueError("half written"), KeyboardInterrupt()])
def test_failure_keeps_the_old_file_and_leaves_no_temporary(tmp_path, error):
    target = tmp_path / "figure.png"
    target.write_bytes(b"old picture")
    with pytest.raises(type(error)):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half a pic")
            raise error
    assert target.read_bytes() == b"old picture"
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]


def test_failure_without_an_old_file_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "sub" / "new.txt") as tmp:
            tmp.write_text("partial")
            raise RuntimeError
    assert list((tmp_path / "sub").iterdir()) == []  # the parent is created, the file is not


def test_block_that_removes_its_temporary_is_an_error_not_a_leftover(tmp_path):
    with pytest.raises(FileNotFoundError):
        with atomic_path(tmp_path / "gone.txt") as tmp:
            tmp.unlink()
    assert list(tmp_path.iterdir()) == []


# -- atomic_directory -------------------------------------------------------------------
def test_directory_swapped_in_whole(tmp_path, umask_022):
    out = tmp_path / "report"
    out.mkdir()
    (out / "index.html").write_text("old")
    with atomic_directory(out) as tmp:
        assert tmp.name.startswith(".report" + TEMP_MARK)
        (tmp / "index.html").write_text("new")
        assert (out / "index.html").read_text() == "old"
    assert (out / "index.html").read_text() == "new"
    assert _mode(out) == 0o755
    assert [p.name for p in tmp_path.iterdir()] == ["report"]


def test_directory_failure_keeps_the_old_one(tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / "index.html").write_text("old")
    with pytest.raises(ValueError):
        with atomic_directory(out) as tmp:
            (tmp / "index.html").write_text("new")
            raise ValueError
    assert (out / "index.html").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report"]


# -- write_csv ----------------------------------------------------------------------------
def _read(path_or_text):
    text = path_or_text if isinstance(path_or_text, str) else path_or_text.read_text()
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], rows[1:]


def test_csv_round_trip_of_floats(tmp_path):
    rng = np.random.default_rng(3)
    cols = {"t": np.linspace(0, 3, 31), "F_t": rng.normal(size=31) * 1e3, "tiny": rng.normal(size=31) * 1e-17}
    cols["F_t"][4] = np.nan
    cols["tiny"][0] = -np.inf
    path = write_csv(tmp_path / "sol.csv", cols)
    header, rows = _read(path)
    assert header == ["t", "F_t", "tiny"]
    data = np.array(rows, dtype=float)
    for j, name in enumerate(header):
        np.testing.assert_allclose(data[:, j], cols[name], rtol=1e-11, atol=0, equal_nan=True)
    np.testing.assert_array_equal(np.loadtxt(path, delimiter=",", skiprows=1), data)


def test_csv_format_is_numpy_savetxt_style():
    cols = {"t": np.array([0.0, 0.1, 1e-20]), "n": np.array([3, -4, 10**13])}
    buf = io.StringIO()
    assert write_csv(buf, cols) is buf
    ref = io.StringIO()
    np.savetxt(ref, np.column_stack([cols["t"]]), fmt="%.12g")
    assert buf.getvalue().splitlines()[1:] == [f"{a},{b}" for a, b in zip(ref.getvalue().split(), ["3", "-4", "10000000000000"])]


def test_csv_round_trip_of_a_table_with_text(tmp_path):
    cols = {
        "method": ["be-redundant", "bdf2", 'say "hi"'],
        "dt": [0.1, 0.05, 0.025],
        "newton": [117, 207, np.nan],
        "failure": ["", "Newton failed at t = 1.5 s, residual 1e-3\nsecond line", ""],
    }
    path = write_csv(tmp_path / "table.csv", cols, fmt="%.6g")
    header, rows = _read(path)
    assert header == list(cols)
    assert [r[0] for r in rows] == cols["method"]
    assert [r[3] for r in rows] == cols["failure"]
    assert [r[1] for r in rows] == ["0.1", "0.05", "0.025"]
    assert [r[2] for r in rows] == ["117", "207", "nan"]  # integers exact, floats by fmt


def test_csv_columns_of_unequal_length_write_nothing(tmp_path):
    with pytest.raises(ValueError, match="one length"):
        write_csv(tmp_path / "bad.csv", {"t": [0.0, 1.0], "x": [1.0]})
    with pytest.raises(ValueError, match="one-dimensional"):
        write_csv(tmp_path / "bad.csv", {"t": np.zeros((2, 2))})
    assert list(tmp_path.iterdir()) == []


# -- errors name the target, never the temporary ------------------------------------------
def test_unwritable_directory_names_the_target_not_a_temporary(tmp_path, monkeypatch):
    import tempfile

    def refuse(*args, dir=None, prefix="", suffix="", **kw):
        name = os.path.join(dir, f"{prefix}abcdefgh{suffix}")
        raise PermissionError(13, "Permission denied", name)

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(PermissionError) as err:
        write_text(tmp_path / "out.csv", "x")
    assert err.value.filename == str(tmp_path / "out.csv")
    assert TEMP_MARK not in str(err.value) and str(tmp_path) in str(err.value)


def test_error_inside_the_block_about_the_temporary_names_the_target(tmp_path):
    target = tmp_path / "plot.png"
    with pytest.raises(OSError) as err:
        with atomic_path(target) as tmp:
            (target / "inside").mkdir(parents=True)  # the rename onto a non-empty directory fails
    assert TEMP_MARK not in str(err.value)
    assert str(target) in str(err.value)


# -- stale temporaries --------------------------------------------------------------------
@pytest.fixture(scope="module")
def dead_pid() -> int:
    """The id of a process that has ended."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _age(path, seconds: float) -> None:
    t = os.stat(path).st_mtime - seconds
    os.utime(path, (t, t))


def test_temporaries_of_a_killed_writer_are_removed_by_the_next_write(tmp_path, dead_pid):
    killed = tmp_path / f".big{TEMP_MARK}{dead_pid}-k1lled9x.tmp.csv"
    killed.write_text("half of the rows")
    legacy_old = tmp_path / f".big{TEMP_MARK}0ld5tyle.tmp.csv"  # servodae 0.1.0 names carry no pid
    legacy_old.write_text("x")
    _age(legacy_old, 120)
    legacy_new = tmp_path / f".fresh{TEMP_MARK}n3wstyle.tmp.csv"
    legacy_new.write_text("x")  # could be a writer of 0.1.0 that is still running
    alive = tmp_path / f".other{TEMP_MARK}{os.getppid()}-l1ving9x.tmp.png"
    alive.write_text("being written")
    report_tmp = tmp_path / f".report{TEMP_MARK}{dead_pid}-r3port9x.tmp"
    (report_tmp / "fig").mkdir(parents=True)
    (report_tmp / "fig" / "a.png").write_bytes(b"png")
    mine = tmp_path / f"notes{TEMP_MARK}keep.tmp"  # not hidden: not servodae's naming
    mine.write_text("keep")
    (tmp_path / "big.csv").write_text("old")
    write_text(tmp_path / "big.csv", "new")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["big.csv", legacy_new.name, alive.name, mine.name])
    assert (tmp_path / "big.csv").read_text() == "new"


def test_a_swap_cut_between_its_renames_is_undone(tmp_path, dead_pid):
    aside = tmp_path / f".report{TEMP_MARK}{dead_pid}-sw4pped.old"
    aside.mkdir()
    (aside / "index.html").write_text("the old report")
    with atomic_path(tmp_path / "other.txt") as tmp:
        tmp.write_text("x")
    assert (tmp_path / "report" / "index.html").read_text() == "the old report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.txt", "report"]


def test_directory_check_before_the_swap_keeps_the_old_one(tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / "index.html").write_text("old")

    def refuse(path):
        raise FileExistsError(f"{path} changed")

    with pytest.raises(FileExistsError):
        with atomic_directory(out, check=refuse) as tmp:
            (tmp / "index.html").write_text("new")
    assert (out / "index.html").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report"]


# -- issue 22: rewritten errors end with the user's file; writing through links ------------
def test_rewritten_error_names_one_file_and_keeps_its_kind(tmp_path, monkeypatch):
    """An error about the temporary is rewritten to name the target, with no
    trailing " -> None" of a cleared second file name (issue 22, item 15)."""
    import tempfile

    def refuse(*args, dir=None, prefix="", suffix="", **kw):
        raise PermissionError(13, "Permission denied", os.path.join(dir, f"{prefix}abcdefgh{suffix}"), os.path.join(dir, "other"))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(PermissionError) as err:
        write_text(tmp_path / "out.csv", "x")
    text = str(err.value)
    assert "None" not in text and text.endswith(f"'{tmp_path / 'out.csv'}'"), text
    assert err.value.filename2 is None and err.value.errno == 13


def test_error_inside_the_block_has_no_trailing_none(tmp_path):
    target = tmp_path / "plot.png"
    with pytest.raises(OSError) as err:
        with atomic_path(target):
            (target / "inside").mkdir(parents=True)
    assert "-> None" not in str(err.value), str(err.value)


def test_a_symbolic_link_is_written_through_and_kept(tmp_path, umask_022):
    """The file a link points to is replaced whole; the link stays a link (issue 22, item 8)."""
    data = tmp_path / "data"
    data.mkdir()
    real = data / "result.csv"
    real.write_text("old\n")
    link = tmp_path / "result.csv"
    link.symlink_to(real)
    chain = tmp_path / "latest.csv"
    chain.symlink_to(link)  # a link to a link
    with atomic_path(chain) as tmp:
        assert tmp.parent == data  # the temporary beside the real file: one rename on one file system
        tmp.write_text("new\n")
        assert real.read_text() == "old\n"
    assert chain.is_symlink() and link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new\n" and _mode(real) == 0o644
    assert sorted(p.name for p in data.iterdir()) == ["result.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "latest.csv", "result.csv"]
    write_csv(link, {"t": [0.0]})
    assert link.is_symlink() and real.read_text() == "t\n0\n"


def test_a_failed_write_through_a_link_changes_nothing(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    with pytest.raises(ValueError):
        with atomic_path(link) as tmp:
            tmp.write_text("half")
            raise ValueError
    assert link.is_symlink() and real.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.txt", "real.txt"]


def test_dangling_and_looping_links(tmp_path):
    link = tmp_path / "new.txt"
    link.symlink_to(tmp_path / "made.txt")
    write_text(link, "x")  # as open(link, "w"): the file the link names is created
    assert link.is_symlink() and (tmp_path / "made.txt").read_text() == "x"
    lost = tmp_path / "lost.txt"
    lost.symlink_to(tmp_path / "nowhere" / "f.txt")
    with pytest.raises(FileNotFoundError) as err:
        write_text(lost, "x")
    assert err.value.filename == str(lost) and "nowhere" in str(err.value) and TEMP_MARK not in str(err.value)
    assert not (tmp_path / "nowhere").exists()  # no folder made at the end of a link
    loop = tmp_path / "loop.txt"
    loop.symlink_to(loop)
    with pytest.raises(OSError) as err:
        write_text(loop, "x")
    assert err.value.filename == str(loop) and "itself" in str(err.value)
    assert loop.is_symlink()


def test_a_directory_link_is_swapped_through(tmp_path):
    real = tmp_path / "reports" / "r1"
    real.mkdir(parents=True)
    (real / "index.html").write_text("old")
    link = tmp_path / "report"
    link.symlink_to(real)
    with atomic_directory(link) as tmp:
        assert tmp.parent == real.parent
        (tmp / "index.html").write_text("new")
    assert link.is_symlink() and (real / "index.html").read_text() == "new"
    assert sorted(p.name for p in real.parent.iterdir()) == ["r1"]
