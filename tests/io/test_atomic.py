"""Atomic outputs keep the user's umask: a lab group can read what dmpctl writes (mkstemp alone gives 0600)."""

from __future__ import annotations

import contextlib
import os
import stat
from pathlib import Path

import pytest

from dmpctl.io.atomic import atomic_write_bytes, staged_dir, staged_file


@contextlib.contextmanager
def umask(mask: int):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077, 0o027])
def test_every_atomic_writer_gives_the_mode_open_would(tmp_path, mask):
    with umask(mask):
        plain = tmp_path / "plain.txt"
        plain.write_text("x")  # the reference: what an ordinary open() creates
        atomic_write_bytes(tmp_path / "a.bin", b"data")
        with staged_file(tmp_path / "b.bin") as tmp:
            tmp.write_bytes(b"data")
        with staged_dir(tmp_path / "out") as stage:
            (stage / "c.csv").write_text("t\n0\n")
            atomic_write_bytes(stage / "d.png", b"png")  # a figure written inside a staged directory
    expected = 0o666 & ~mask
    assert mode(plain) == expected
    for p in (tmp_path / "a.bin", tmp_path / "b.bin", tmp_path / "out" / "c.csv", tmp_path / "out" / "d.png"):
        assert mode(p) == expected, (p.name, oct(mode(p)))


def test_the_umask_is_read_and_left_as_it_was(tmp_path):
    from dmpctl.io.atomic import current_umask

    with umask(0o027):
        assert current_umask() == 0o027
        atomic_write_bytes(tmp_path / "a", b"")
        assert os.umask(0o027) == 0o027


def test_fit_and_generate_outputs_are_group_readable(tmp_path, pipeline):
    """End to end: model, figures and every generate output carry 0666 & ~umask, not 0600."""
    from helpers.cli import run_cli

    with umask(0o002):
        code, _, err = run_cli("fit", *sorted(pipeline["task"].glob("*.csv")), "--out", tmp_path / "m.json")
        assert code == 0, err
        code, _, err = run_cli("generate", tmp_path / "m.json", "--out", tmp_path / "holes")
        assert code == 0, err
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert any(p.suffix == ".png" for p in files) and any(p.name == "manifest.json" for p in files)
    wrong = {p.name: oct(mode(p)) for p in files if mode(p) != 0o664}
    assert not wrong


def test_a_new_output_directory_gets_the_mode_mkdir_would(tmp_path):
    with umask(0o027), staged_dir(tmp_path / "new") as stage:
        (stage / "a.csv").write_text("1\n")
    assert mode(tmp_path / "new") == 0o750 and (tmp_path / "new" / "a.csv").read_text() == "1\n"
    assert [p.name for p in tmp_path.iterdir()] == ["new"]  # no staging directory left


def test_rewriting_a_directory_replaces_its_files_keeps_the_others_and_its_mode(tmp_path):
    out = tmp_path / "holes"
    with staged_dir(out) as stage:
        (stage / "hole_1.csv").write_text("old\n")
        (stage / "notes.txt").write_text("the user's\n")
    os.chmod(out, 0o750)
    kept = (out / "notes.txt").stat().st_ino
    with staged_dir(out) as stage:
        (stage / "hole_1.csv").write_text("new\n")
        (stage / "hole_2.csv").write_text("new\n")
    assert sorted(p.name for p in out.iterdir()) == ["hole_1.csv", "hole_2.csv", "notes.txt"]
    assert (out / "hole_1.csv").read_text() == "new\n" and (out / "notes.txt").read_text() == "the user's\n"
    assert (out / "notes.txt").stat().st_ino == kept  # the same file (hard-linked across), not a copy
    assert mode(out) == 0o750
    assert sorted(p.name for p in tmp_path.iterdir()) == ["holes"]


def _renameat2_exchange(a: Path, b: Path) -> bool:
    """Swap two directories with glibc's renameat2(AT_FDCWD, a, AT_FDCWD, b, RENAME_EXCHANGE); False where the
    C library or the filesystem cannot."""
    import ctypes

    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2  # glibc >= 2.28
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2  # <fcntl.h>, <linux/fs.h>
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


def test_the_directory_is_exchanged_in_one_step_where_the_system_can(tmp_path):
    """Where renameat2(RENAME_EXCHANGE) works (Linux on ext4, XFS, Btrfs, tmpfs), a rewrite is one exchange:
    `out` is a new directory (a reader holding the old one sees only old files); elsewhere the fallback
    replaced the files one by one in the same directory."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    supported = _renameat2_exchange(a, b)  # can this system exchange here? asked of the C library itself
    assert (b / "x").exists() == supported and (a / "x").exists() == (not supported)

    out = tmp_path / "out"
    with staged_dir(out) as stage:
        (stage / "f").write_text("1")
    before = out.stat().st_ino
    old = os.open(out, os.O_RDONLY)  # a reader that opened the directory before the rewrite
    try:
        with staged_dir(out) as stage:
            (stage / "f").write_text("2")
        assert (out / "f").read_text() == "2"
        assert (out.stat().st_ino != before) == supported
        # the reader's directory: the old one, emptied and removed after the exchange; else the same one
        assert os.listdir(old) == ([] if supported else ["f"])
    finally:
        os.close(old)


def test_nested_directories_symlinks_and_failures_take_the_file_by_file_path(tmp_path):
    out = tmp_path / "runs"
    (out / "positional").mkdir(parents=True)
    (out / "positional" / "episode_1.json").write_text("{}")
    with staged_dir(out) as stage:  # a subdirectory to merge: file by file
        (stage / "positional").mkdir()
        (stage / "positional" / "episode_2.json").write_text("{}")
    assert sorted(p.name for p in (out / "positional").iterdir()) == ["episode_1.json", "episode_2.json"]

    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real)
    with staged_dir(link) as stage:
        (stage / "a").write_text("1")
    assert link.is_symlink() and (real / "a").read_text() == "1"

    with pytest.raises(RuntimeError), staged_dir(real) as stage:
        (stage / "a").write_text("2")
        raise RuntimeError("the stage failed")
    assert (real / "a").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real", "runs"]
