"""Atomic outputs: a failed command leaves no partial files behind.

Files are written to a temporary sibling and renamed into place (rename is atomic on POSIX).
Multi-file outputs are staged in a temporary directory and moved in only when every file is written.
``mkstemp`` creates its file 0600 (private, whatever the umask); every output is given the mode an ordinary
``open()`` would have given it (0666 minus the user's umask) before it is renamed into place, so a lab group
can read what dmpctl writes.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path


def current_umask() -> int:
    """The process's umask, read without changing it where Linux reports it (``os.umask`` sets it to read it)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def ordinary_mode() -> int:
    """The mode ``open(path, "w")`` gives a new file: 0666 minus the umask."""
    return 0o666 & ~current_umask()


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            os.fchmod(fh.fileno(), ordinary_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def staged_dir(out: str | Path) -> Iterator[Path]:
    """Yield a temporary directory; on success its contents are moved into ``out``.

    Existing files in ``out`` with the same names are replaced; other files in ``out`` are kept.
    On any exception the staging directory is deleted and ``out`` is left as it was.

    The move is one step where the system allows (:func:`_swap_in`): a reader sees every old file or every
    new one, never a mix. Elsewhere it goes file by file, each file replaced atomically.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".staging", dir=out.parent))
    try:
        yield stage
        if not _swap_in(stage, out):
            _move_files(stage, out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)  # after a swap: the old directory


def _move_files(stage: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for item in sorted(stage.rglob("*")):
        target = out / item.relative_to(stage)
        if item.is_dir():
            target.mkdir(parents=True, exist_ok=True)
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(item, target)


def _swap_in(stage: Path, out: Path) -> bool:
    """Put the staged directory in the place of ``out`` in one rename; False where it cannot be done that way.

    A new ``out``: the staging directory is renamed to it. An existing one whose entries are all files (or
    links): the files to keep are hard-linked into the stage and the two directories are exchanged at once
    (Linux ``renameat2(RENAME_EXCHANGE)``, ext4, XFS, Btrfs, tmpfs). Besides being all-or-nothing, no file is
    renamed over another: ext4 writes a file renamed over an old one out to disk at once (``auto_da_alloc``):
    the 40 hole CSVs of a ``generate`` run again move in in 29 ms file by file, 2-3 ms exchanged (make bench,
    ``move 40 rewritten hole CSVs``; on tmpfs 2.2 and 1.6 ms). Left file by file: nested
    directories (merged), a symlinked ``out`` (kept a link), an ``out`` owned by another user or group (kept
    theirs), systems without the call.
    """
    try:
        st = os.lstat(out)
    except FileNotFoundError:
        os.chmod(stage, 0o777 & ~current_umask())  # what mkdir gives (mkdtemp makes it 0700)
        try:
            os.rename(stage, out)
        except OSError:  # made meanwhile by someone else: merge file by file
            return False
        return True
    if sys.platform != "linux" or not stat.S_ISDIR(st.st_mode):
        return False
    if (st.st_uid, st.st_gid) != (os.geteuid(), os.stat(stage).st_gid):
        return False
    staged = {p.name: p.is_dir() for p in stage.iterdir()}
    keep = []
    with os.scandir(out) as entries:
        for e in entries:
            if e.is_dir(follow_symlinks=False) or staged.get(e.name, False):
                return False
            if e.name not in staged:
                keep.append(e.name)
    try:
        for name in keep:
            os.link(out / name, stage / name, follow_symlinks=False)
    except OSError:  # a filesystem without hard links
        return False
    os.chmod(stage, stat.S_IMODE(st.st_mode))
    return _exchange(stage, out)


_AT_FDCWD, _RENAME_EXCHANGE = -100, 2  # <fcntl.h>, <linux/fs.h>


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False where the C library or the filesystem cannot."""
    import ctypes

    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2  # glibc >= 2.28
    except (OSError, AttributeError):
        return False
    return renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0


@contextlib.contextmanager
def staged_file(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; renamed onto ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, ordinary_mode())  # the block may have replaced the file: set the mode last
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
