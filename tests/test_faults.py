"""A run killed while it writes (issue 12, item 7).

SIGKILL or SIGTERM during an output write left hidden temporary files of up
to 45 MB that nothing removed.  Now SIGTERM is handled like Ctrl-C (the
temporaries are removed, exit code 128 + 15), and the next run that writes
into the directory removes those of a killed process.  In every case the
old output is intact.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from servodae.io import TEMP_MARK


def _servodae(*args: str, cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "servodae", *args], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _temporaries(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if TEMP_MARK in p.name and p.name != ".servodae-report")


def _size(p: Path) -> int:
    """Bytes in the temporary ``p`` (a file, or a directory of them) so far;
    a file the run renames or removes meanwhile counts as empty."""

    def size(f: Path) -> int:
        try:
            return f.stat().st_size if f.is_file() else 0
        except FileNotFoundError:
            return 0

    if p.is_dir():
        return sum(size(f) for f in p.rglob("*"))
    return size(p)


def _kill_while_writing(proc: subprocess.Popen, folder: Path, sig: int, min_bytes: int, timeout: float = 240) -> subprocess.CompletedProcess:
    """Send ``sig`` once a temporary in ``folder`` holds ``min_bytes``."""
    deadline = time.monotonic() + timeout
    while True:
        tmps = _temporaries(folder)
        if tmps and _size(tmps[0]) >= min_bytes:
            break
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the run ended (exit {proc.returncode}) before its output was half written: {err}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("no temporary appeared in time")
        time.sleep(0.002)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


#: (command line with {out}, the output, bytes in the temporary before the kill)
RUNS = {
    # a 34 MB CSV, written for about 0.7 s
    "solve": (("solve", "planar", "--method", "flat", "--dt", "2e-5", "--out", "big.csv"), "big.csv", 2_000_000),
    # the report directory, killed once its first figures are in
    "reproduce": (("reproduce", "--quick", "--no-progress", "--out", "report"), "report", 50_000),
}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
@pytest.mark.parametrize("command", list(RUNS))
def test_killed_write_keeps_the_old_output_and_leaves_no_temporary(tmp_path, command, sig):
    args, name, min_bytes = RUNS[command]
    target = tmp_path / name
    if command == "reproduce":
        target.mkdir()
        (target / "index.html").write_text("the old report")
        (target / ".servodae-report").write_text("written by servodae reproduce\nindex.html\n")
    else:
        target.write_text("the old output\n")
    before = {p: p.read_bytes() for p in [target, *target.rglob("*")] if p.is_file()}

    res = _kill_while_writing(_servodae(*args, cwd=tmp_path), tmp_path, sig, min_bytes)

    assert {p: p.read_bytes() for p in [target, *target.rglob("*")] if p.is_file()} == before
    if sig == signal.SIGTERM:
        assert res.returncode == 128 + signal.SIGTERM, res.stderr
        assert res.stderr.strip().splitlines()[-1] == "servodae: terminated (SIGTERM); no output files were changed"
        assert _temporaries(tmp_path) == []
    else:
        assert res.returncode == -signal.SIGKILL
        assert _temporaries(tmp_path)  # nothing can clean up after SIGKILL ...
    # ... but the next run that writes here does
    again = subprocess.run(
        [sys.executable, "-m", "servodae", "solve", "planar", "--method", "flat", "--dt", "0.5", "--out", "small.csv"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )
    assert again.returncode == 0, again.stderr
    assert _temporaries(tmp_path) == []
    assert {p: p.read_bytes() for p in [target, *target.rglob("*")] if p.is_file()} == before
