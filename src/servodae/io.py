"""Output files, written whole or not at all: servodae's one atomic writer
and its one CSV writer.

* :func:`atomic_path` -- a temporary path next to the target, renamed onto
  it when the block succeeds and removed when it fails;
* :func:`atomic_directory` -- the same for a directory (the report);
* :func:`write_text` -- a text file, atomically;
* :func:`write_csv` -- named columns as CSV, to a file (atomically) or to an
  open stream.

Temporaries are hidden and carry servodae's mark and the writer's process
id, ``.<stem>.servodae-<pid>-<random>.tmp<suffix>``, in the target's own
directory (so the final ``os.replace`` is a rename on one file system).  The
target's suffix comes last because some writers choose the format by it
(Pillow's GIF, ffmpeg).  Finished files get the mode of a normally created
file (``0o666`` less the umask), not the ``0o600`` of :func:`tempfile.mkstemp`.

A target that is a symbolic link is written through: the file the link
points to is replaced atomically (its temporary in that file's directory)
and the link stays, as ``open(path, "w")`` would leave it; a link to a
missing file creates that file when its folder exists.  Errors name the
path the caller gave.

A process killed with SIGKILL cannot remove its temporaries; the next write
into the same directory does (:func:`remove_stale_temporaries`: those whose
process is gone).  Errors name the target, never the temporary.

Examples
--------
>>> import io, numpy as np
>>> buf = io.StringIO()
>>> _ = write_csv(buf, {"t": np.array([0.0, 0.5]), "F_t": [1.25, -3.0], "note": ["rest", "a, b"]})
>>> print(buf.getvalue(), end="")
t,F_t,note
0,1.25,rest
0.5,-3,"a, b"
"""

from __future__ import annotations

import contextlib
import errno
import numbers
import os
import re
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

__all__ = ["atomic_path", "atomic_directory", "write_text", "write_csv", "remove_stale_temporaries", "TEMP_MARK"]

#: Part of the name of every temporary file or directory servodae writes.
TEMP_MARK = ".servodae-"

#: ``.<name>.servodae-[<pid>-]<random>.tmp<suffix>`` or ``....old`` (the
#: previous directory during a swap); names without a pid are of servodae
#: 0.1.0 and count as stale after :data:`STALE_AFTER` seconds.
_TEMP_NAME = re.compile(r"^\.(?P<name>.*)" + re.escape(TEMP_MARK) + r"(?:(?P<pid>\d+)-)?[A-Za-z0-9_]{6,}\.(?P<kind>tmp|old)")

#: Age in seconds after which a temporary without a process id is stale,
#: and one whose process id is alive is taken for a reused id.
STALE_AFTER = 60.0
_REUSED_PID_AFTER = 24 * 3600.0


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; move it onto ``path`` on success.

    The block writes the temporary file (it exists, empty, when the block
    starts).  When the block returns, the file gets the usual mode and
    replaces ``path`` in one rename; on any exception (``KeyboardInterrupt``
    included) it is removed and ``path`` is left as it was.  Missing parent
    directories are created, and stale temporaries in the parent removed
    (:func:`remove_stale_temporaries`).

    Parameters
    ----------
    path : path-like
        The target file.

    Yields
    ------
    Path
        ``<dir>/.<stem>.servodae-<pid>-<random>.tmp<suffix>``.
    """
    path = Path(path)
    with _naming(path):
        target = _through_links(path)
        if target == path:
            path.parent.mkdir(parents=True, exist_ok=True)
    with _naming(path, target.parent):
        remove_stale_temporaries(target.parent)
        fd, name = tempfile.mkstemp(dir=target.parent, prefix=_prefix(target.stem), suffix=f".tmp{target.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        with _naming(path, target.parent):
            yield tmp
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _through_links(path: Path) -> Path:
    """The file a symbolic link ``path`` points to (through every link of a
    chain), else ``path``: a rename onto the link would replace the link,
    leaving the file the user named unchanged."""
    if not path.is_symlink():
        return path
    try:
        return Path(os.path.realpath(path, strict=True))
    except FileNotFoundError:  # a dangling link: create the file it names
        target = Path(os.path.realpath(path))
        if not target.parent.is_dir():
            raise FileNotFoundError(errno.ENOENT, f"{os.strerror(errno.ENOENT)} (the symbolic link points into the missing folder {target.parent})", str(path)) from None
        return target
    except OSError as e:  # a loop of links
        raise OSError(e.errno, f"{e.strerror or 'cannot resolve'} (a symbolic link that points to itself)", str(path)) from None


def _prefix(name: str) -> str:
    return f".{name}{TEMP_MARK}{os.getpid()}-"


@contextlib.contextmanager
def _naming(path: Path, folder: Path | None = None):
    """Make an :class:`OSError` about a temporary name ``path`` instead: the
    user never heard of the temporary (``folder``: where the temporary is,
    when ``path`` is a symbolic link to a file elsewhere)."""
    try:
        yield
    except OSError as e:
        if not any(isinstance(f, str) and TEMP_MARK in os.path.basename(f) for f in (e.filename, e.filename2)):
            raise
        strerror = e.strerror or type(e).__name__
        if e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            strerror = f"{strerror} (cannot write in {folder or path.parent})"
        # a new error, not the old one renamed: OSError keeps a second file
        # name once set, and prints a cleared one as " -> None"
        raise OSError(e.errno, strerror, str(path)).with_traceback(e.__traceback__) from None


@contextlib.contextmanager
def atomic_directory(path, check=None) -> Iterator[Path]:
    """Yield an empty temporary directory next to ``path``; it becomes
    ``path`` on success and is removed on failure.

    An existing ``path`` is moved aside first and deleted after the swap, so
    at every moment ``path`` is either the old directory or the new one
    (apart from the instant between the two renames; a process killed just
    there leaves the old directory aside, and the next write puts it back).

    Parameters
    ----------
    path : path-like
        The target directory.
    check : callable, optional
        ``check(path)`` is called on an existing ``path`` just before it is
        replaced (the block may have run for minutes): raise to keep it.
    """
    given = Path(path)
    with _naming(given):
        path = _through_links(given)
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path.parent)
        tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=_prefix(path.name), suffix=".tmp"))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        old = None
        if path.exists():
            if check is not None:
                check(path)
            old = Path(tempfile.mkdtemp(dir=path.parent, prefix=_prefix(path.name), suffix=".old"))
            os.rmdir(old)
            os.replace(path, old)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def remove_stale_temporaries(directory) -> list[Path]:
    """Remove the temporaries of servodae's naming in ``directory`` that no
    running writer owns; returns what was removed.

    A temporary is stale when its process is gone (or when it carries no
    process id and is older than :data:`STALE_AFTER` seconds).  A directory
    put aside during a swap (``.<name>.servodae-<pid>-<random>.old``) is
    moved back to ``<name>`` when that is missing: the swap was cut between
    its two renames.  Other files are never touched.
    """
    directory = Path(directory)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        m = _TEMP_NAME.match(entry.name)
        if m is None or not _is_stale(m.group("pid"), entry, now):
            continue
        p = Path(entry.path)
        with contextlib.suppress(OSError):
            if m.group("kind") == "old" and entry.is_dir(follow_symlinks=False):
                target = directory / m.group("name")
                if not os.path.lexists(target):
                    os.replace(p, target)
                    continue
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(p)
            else:
                os.unlink(p)
            removed.append(p)
    return removed


def _is_stale(pid: str | None, entry: os.DirEntry, now: float) -> bool:
    try:
        age = now - entry.stat(follow_symlinks=False).st_mtime
    except OSError:
        return False
    if pid is None:
        return age > STALE_AFTER
    if int(pid) == os.getpid():
        return False
    return not _alive(int(pid)) or age > _REUSED_PID_AFTER


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # another user's process (or an id we cannot test): keep
    return True


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


# -- CSV ----------------------------------------------------------------------------------
def write_csv(target, columns: Mapping[str, Any], *, fmt: str = "%.12g"):
    """Named columns as CSV: a header line of the names, then one line per row.

    Parameters
    ----------
    target : path-like or text stream
        A file name (written atomically, see :func:`atomic_path`) or an open
        text stream such as ``sys.stdout`` (written as is).
    columns : mapping of str -> sequence, all of one length
        Column name -> values.  Floats are written with ``fmt``, integers
        exactly, anything else (text, missing cells ``""``) as ``str``;
        cells with a comma, a quote or a line break are quoted as the
        :mod:`csv` module reads them.
    fmt : str
        ``%``-format of the floats; the default ``%.12g`` keeps 12
        significant digits (NumPy's ``savetxt`` style: ``nan``, ``inf``).

    Returns
    -------
    Path or the stream
    """
    names = [str(n) for n in columns]
    cols = [_column(n, columns[n], fmt) for n in columns]
    lengths = {len(v) for _, v in cols}
    if len(lengths) > 1:
        sizes = ", ".join(f"{n} {len(v)}" for n, (_, v) in zip(names, cols))
        raise ValueError(f"CSV columns must have one length, got {sizes}")
    row = ",".join(f for f, _ in cols) + "\n"
    if hasattr(target, "write"):
        _write_rows(target, names, row, cols)
        return target
    path = Path(target)
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            _write_rows(fh, names, row, cols)
    return path


def _write_rows(fh, names: Sequence[str], row: str, cols) -> None:
    fh.write(",".join(_quote(n) for n in names) + "\n")
    if cols:
        fh.writelines(row % r for r in zip(*(v for _, v in cols)))


def _column(name, values, fmt: str) -> tuple[str, list]:
    """(``%``-format of the cells, list of cell values) of one column:
    one format for a column of floats or of integers, text otherwise."""
    arr = values if isinstance(values, np.ndarray) else None
    if arr is not None and arr.ndim != 1:
        raise ValueError(f"CSV column {name!r} must be one-dimensional, got an array of shape {arr.shape}")
    if arr is not None and arr.dtype.kind == "f":
        return fmt, arr.tolist()
    if arr is not None and arr.dtype.kind in "iu":
        return "%d", arr.tolist()
    cells = list(values.tolist() if arr is not None else values)
    if all(_is_float(v) for v in cells):
        return fmt, [float(v) for v in cells]
    if all(_is_int(v) for v in cells):
        return "%d", [int(v) for v in cells]
    return "%s", [_quote(fmt % v if _is_float(v) else str(v)) for v in cells]


def _is_float(v) -> bool:
    return isinstance(v, (float, np.floating))


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _quote(text: str) -> str:
    """The cell as :func:`csv.writer` writes it (minimal quoting)."""
    if any(c in text for c in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text
