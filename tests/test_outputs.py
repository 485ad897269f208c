"""Writing the user's files safely: ``ostlab.outputs`` (SPEC.md chapter 22, R2201-R2205)."""

from __future__ import annotations

import os
import stat

import pytest

from ostlab.outputs import (
    check_outputs,
    get_ledger_path,
    is_ostlab_file,
    open_output,
    remove_output,
    write_output,
)
from ostlab.spec.errors import InputError


def test_foreign_file_is_never_overwritten_without_force_R2201(tmp_path):
    p = tmp_path / "s.json"
    p.write_text("the user's scenario")
    with pytest.raises(InputError, match="not written by ostlab.*--force"):
        write_output(p, "new")
    assert p.read_text() == "the user's scenario"
    write_output(p, "new", force=True)
    assert p.read_text() == "new"


def test_own_file_may_be_replaced_until_the_user_edits_it_R2201_R2205(tmp_path):
    p = tmp_path / "out.txt"
    write_output(p, "one")
    assert is_ostlab_file(p)
    write_output(p, "two")
    assert p.read_text() == "two"
    p.write_text("edited by hand")
    assert not is_ostlab_file(p)
    with pytest.raises(InputError):
        write_output(p, "three")


def test_identical_bytes_and_directories_R2201(tmp_path):
    p = tmp_path / "same.txt"
    p.write_text("x")
    write_output(p, "x")  # nothing is lost: allowed
    with pytest.raises(InputError, match="is a directory"):
        write_output(tmp_path, "x", force=True)


def test_refusal_names_every_file_before_writing_any_R2202(tmp_path):
    paths = [tmp_path / f"f{i}.txt" for i in range(7)]
    for p in paths[1:]:
        p.write_text("mine")
    with pytest.raises(InputError) as err:
        check_outputs(paths)
    msg = str(err.value)
    assert "f1.txt" in msg and "f5.txt" in msg and "and 1 more" in msg and "f0.txt" not in msg
    assert "\n" not in msg
    assert not paths[0].exists()


def test_interrupted_write_leaves_target_and_no_temp_file_R2203(tmp_path):
    p = tmp_path / "trace.mcap"
    write_output(p, b"old complete")
    with pytest.raises(RuntimeError):
        with open_output(p) as fh:
            fh.write(b"half of the new")
            raise RuntimeError("interrupted")
    assert p.read_bytes() == b"old complete"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["trace.mcap"]


def test_mode_new_and_kept_R2203(tmp_path):
    p = tmp_path / "a.txt"
    old = os.umask(0o022)
    try:
        write_output(p, "a")
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o644
    p.chmod(0o600)
    write_output(p, "b")
    assert stat.S_IMODE(p.stat().st_mode) == 0o600


def test_every_new_file_gets_0666_less_the_umask_and_the_umask_is_kept_R2203(tmp_path):
    """R2203: each new output gets 0666 less the umask, the second as the first; reading the umask
    to compute that leaves the process's umask as it was (files it creates later keep it too)."""
    old = os.umask(0o027)
    try:
        write_output(tmp_path / "one.txt", "1")
        with open_output(tmp_path / "two.bin", "wb") as fh:
            fh.write(b"2")
        after = os.umask(0o027)
        (tmp_path / "plain.txt").write_text("3")  # a file this process creates without ostlab
    finally:
        os.umask(old)
    assert after == 0o027
    for name in ("one.txt", "two.bin", "plain.txt"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o640, name


def test_unwritable_outputs_are_bad_input_R2204(tmp_path):
    with pytest.raises(InputError, match="cannot write: No space left on device"):
        write_output("/dev/full", b"x" * 10)
    with pytest.raises(InputError, match="cannot write"):
        write_output(tmp_path / "no" / "such" / "dir.txt", "x")
    write_output("/dev/null", "fine")  # a device is written through, not replaced
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_dash_is_standard_output_R2204(capsysbinary):
    write_output("-", b"to stdout\n")
    assert capsysbinary.readouterr().out == b"to stdout\n"


def test_ledger_records_and_unreadable_ledger_never_fails_R2205(tmp_path, monkeypatch):
    p = tmp_path / "x.txt"
    write_output(p, "x")
    assert os.path.realpath(p) in get_ledger_path().read_text()
    monkeypatch.setenv("OSTLAB_STATE_DIR", "/proc/no-such-place")
    q = tmp_path / "y.txt"
    write_output(q, "y")  # the ledger cannot be written: the output still is
    assert q.read_text() == "y" and not is_ostlab_file(q)


def test_remove_output_only_removes_own_files_R2201(tmp_path):
    mine, theirs = tmp_path / "mine.txt", tmp_path / "theirs.txt"
    write_output(mine, "m")
    theirs.write_text("t")
    assert remove_output(mine) and not mine.exists()
    assert not remove_output(theirs) and theirs.exists()


def test_remove_output_never_follows_a_symlink_R2229(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    precious = outside / "p.txt"
    write_output(precious, "precious")  # even a file ostlab wrote is not reached through a link
    folder = tmp_path / "v"
    folder.mkdir()
    (folder / "x.json").symlink_to(precious)
    assert not remove_output(folder / "x.json", root=folder, force=True)
    assert precious.read_text() == "precious" and (folder / "x.json").is_symlink()
    (folder / "sub").symlink_to(outside, target_is_directory=True)  # a folder link out of the root
    assert not remove_output(folder / "sub" / "p.txt", root=folder)
    assert precious.read_text() == "precious"


def test_remove_output_judges_the_file_it_removes_R2229(tmp_path, monkeypatch):
    """The file is moved aside first, so a file swapped in after a check is never the one deleted."""
    import ostlab.outputs as outputs

    p = tmp_path / "own.txt"
    write_output(p, "ostlab's")
    real_place = outputs._place_new
    calls = []

    def swap_then_move(src, dst):  # the user replaces the file just before ostlab moves it aside
        if not calls:
            os.unlink(src)
            with open(src, "w") as fh:
                fh.write("the user's")
        calls.append(1)
        return real_place(src, dst)

    monkeypatch.setattr(outputs, "_place_new", swap_then_move)
    assert not remove_output(p)
    assert p.read_text() == "the user's"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["own.txt"]


def test_no_manifest_vouches_for_a_file_R2227(tmp_path):
    """Only the ledger makes a file ostlab's: a file the folder supplies with a matching digest does not."""
    p = tmp_path / "x.json"
    p.write_text("the user's")
    assert not is_ostlab_file(p)
    with pytest.raises(InputError, match="not written by ostlab"):
        check_outputs([p])
    assert not remove_output(p, root=tmp_path)
    assert p.read_text() == "the user's"


@pytest.mark.parametrize("existing", [False, True])
def test_a_file_that_appears_during_a_write_is_kept_R2228(tmp_path, existing):
    """The check runs first; a file the user puts there meanwhile survives the final step (R2228), and
    ostlab's finished output is saved beside it under a name the error gives."""
    p = tmp_path / "late.mcap"
    if existing:
        write_output(p, b"ostlab's earlier trace")  # ostlab's own: the check allows replacing it
    with pytest.raises(InputError) as err:
        with open_output(p) as fh:
            fh.write(b"the new trace")
            os.replace(tmp_path / _write_plain(tmp_path, "mine"), p)  # the user's file lands at the target
    assert p.read_text() == "mine"
    kept = tmp_path / "late.ostlab-new.mcap"
    assert kept.read_bytes() == b"the new trace" and str(kept) in str(err.value)
    assert "\n" not in str(err.value)
    assert not [x for x in tmp_path.iterdir() if x.name.endswith(".ostlab-tmp")]


def test_the_kept_names_end_at_ostlab_new_999_R2228(tmp_path):
    """R2228: the finished output is saved beside a file that appeared as `<stem>.ostlab-new<ext>`,
    then -2, ..., up to -999, never replacing one; with all 999 taken it is discarded and the line says
    no free name was found (the file that appeared is kept either way)."""
    p = tmp_path / "late.mcap"
    taken = [tmp_path / "late.ostlab-new.mcap"] + [tmp_path / f"late.ostlab-new-{n}.mcap" for n in range(2, 999)]
    for q in taken:
        q.write_text("taken")
    for last in (tmp_path / "late.ostlab-new-999.mcap", None):
        with pytest.raises(InputError) as err:
            with open_output(p) as fh:
                fh.write(b"the new trace")
                os.replace(tmp_path / _write_plain(tmp_path, "mine"), p)
        assert p.read_text() == "mine" and all(q.read_text() == "taken" for q in taken)
        if last is not None:
            assert last.read_bytes() == b"the new trace" and str(last) in str(err.value) and is_ostlab_file(last)
            taken.append(last)
            last.write_text("taken")
        else:
            assert "no free name was found for the new output" in str(err.value)
        assert sorted(x.name for x in tmp_path.iterdir() if not x.name.startswith("late.ostlab-new")) == ["late.mcap"]
        p.unlink()
    assert len(taken) == 999


def test_own_file_is_replaced_and_force_replaces_anything_R2228(tmp_path):
    p = tmp_path / "t.mcap"
    write_output(p, b"one")
    with open_output(p) as fh:  # still ostlab's at the final step: replaced
        fh.write(b"two")
    assert p.read_bytes() == b"two"
    with open_output(p, force=True) as fh:
        fh.write(b"three")
        p.write_text("mine")
    assert p.read_bytes() == b"three"


@pytest.mark.parametrize("atomic", ["renameat2", "no flagged rename", "no C library", "a C library without either call"])
def test_final_step_without_atomic_renames_keeps_the_race_rule_R2228(tmp_path, monkeypatch, atomic):
    """Where renameat2/renamex_np are missing (or no C library can be loaded), link(2) and a rename aside
    keep R2228 (negative control: a plain os.replace commit loses the user's file)."""
    import ostlab.outputs as outputs

    if atomic == "no flagged rename":
        monkeypatch.setattr(outputs, "_rename_flagged", lambda src, dst, exchange: False)
    elif atomic in ("no C library", "a C library without either call"):
        monkeypatch.setattr(outputs, "_get_libc", lambda: False if atomic == "no C library" else object())
        write_output(tmp_path / "plain.txt", "written")
        assert (tmp_path / "plain.txt").read_text() == "written"
    for existing in (False, True):
        p = tmp_path / f"f{existing}.txt"
        if existing:
            write_output(p, "old")
        with pytest.raises(InputError):
            with open_output(p) as fh:
                fh.write(b"new")
                os.replace(tmp_path / _write_plain(tmp_path, "mine"), p)
        assert p.read_text() == "mine"
    monkeypatch.setattr(outputs, "_commit", lambda tmp, real, force, shown: os.replace(tmp, real))
    p = tmp_path / "broken.txt"
    with open_output(p) as fh:
        fh.write(b"new")
        os.replace(tmp_path / _write_plain(tmp_path, "mine"), p)
    assert p.read_text() != "mine"  # the broken commit is caught by the assertions above


class _MacLibc:
    """A C library with macOS's renamex_np(2) only (no renameat2): RENAME_SWAP = 0x2 and RENAME_EXCL =
    0x4 as <stdio.h> defines them; any other flags fail with EINVAL. It records the flags it is given."""

    def __init__(self):
        self.flags = []

    def renamex_np(self, a: bytes, b: bytes, flags: int) -> int:
        import ctypes
        import errno

        self.flags.append(flags)
        if flags == 0x4:  # RENAME_EXCL
            if os.path.lexists(b):
                ctypes.set_errno(errno.EEXIST)
                return -1
            os.rename(a, b)
            return 0
        if flags == 0x2:  # RENAME_SWAP
            os.rename(a, a + b".swap")
            os.rename(b, a)
            os.rename(a + b".swap", b)
            return 0
        ctypes.set_errno(errno.EINVAL)
        return -1


def test_macos_final_step_uses_renamex_np_with_rename_excl_and_swap_R2228(tmp_path, monkeypatch):
    """R2228 on macOS: a free target is taken by renamex_np with RENAME_EXCL and a file found there is
    swapped out with RENAME_SWAP (not the link(2) fallback); the user's file that appeared is kept."""
    import ostlab.outputs as outputs

    libc = _MacLibc()
    monkeypatch.setattr(outputs, "_libc", libc)
    p = tmp_path / "m.txt"
    write_output(p, "one")  # free target
    assert p.read_text() == "one" and libc.flags == [0x4]
    write_output(p, "two")  # ostlab's own file there: excl fails, swap, judged ostlab's
    assert p.read_text() == "two" and libc.flags == [0x4, 0x4, 0x2]
    with pytest.raises(InputError):
        with open_output(p) as fh:
            fh.write(b"new")
            os.replace(tmp_path / _write_plain(tmp_path, "mine"), p)
    assert p.read_text() == "mine" and set(libc.flags) == {0x2, 0x4}


def _write_plain(folder, text: str) -> str:
    name = "plain-user-file.txt"
    (folder / name).write_text(text)
    return name


def test_ledger_location_line_format_and_torn_lines_R2205(tmp_path, monkeypatch):
    """R2205's three places, its one-line format, and lines that never make a file ostlab's."""
    import hashlib
    import json

    monkeypatch.delenv("OSTLAB_STATE_DIR", raising=False)
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "xdg"))
    assert get_ledger_path() == tmp_path / "xdg" / "ostlab" / "outputs.jsonl"
    monkeypatch.delenv("XDG_STATE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert get_ledger_path() == tmp_path / "home" / ".local" / "state" / "ostlab" / "outputs.jsonl"
    monkeypatch.setenv("OSTLAB_STATE_DIR", str(tmp_path / "state"))
    assert get_ledger_path() == tmp_path / "state" / "outputs.jsonl"
    p = tmp_path / "out.txt"
    write_output(p, "hello")
    line = get_ledger_path().read_text(encoding="utf-8")
    digest = hashlib.sha256(b"hello").hexdigest()
    assert line == json.dumps({"path": os.path.realpath(p), "sha256": digest}, separators=(",", ":")) + "\n"
    # torn, foreign and malformed lines before and after the real one are skipped, never fatal
    q = tmp_path / "other.txt"
    q.write_text("mine")
    with open(get_ledger_path(), "a", encoding="utf-8") as fh:
        fh.write('{"path": "' + os.path.realpath(q) + '"}\n[1, 2]\n{"pa\n')
    assert is_ostlab_file(p) and not is_ostlab_file(q)
    get_ledger_path().write_text('{"pa\n' + line, encoding="utf-8")
    assert is_ostlab_file(p)


def test_the_first_write_on_a_fresh_home_creates_the_ledger_folders_R2205(tmp_path, monkeypatch):
    """R2205: on a machine where ~/.local/state does not exist yet, the first file ostlab writes creates the
    ledger's folders with their parents and is recorded, so ostlab may replace it later."""
    monkeypatch.delenv("OSTLAB_STATE_DIR", raising=False)
    monkeypatch.delenv("XDG_STATE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert not (tmp_path / "home").exists()  # none of the ledger's folders is there before
    p = tmp_path / "out.txt"
    write_output(p, "one")
    assert get_ledger_path() == tmp_path / "home" / ".local" / "state" / "ostlab" / "outputs.jsonl"
    assert get_ledger_path().is_file() and is_ostlab_file(p)
    write_output(p, "two")  # replaced without --force: the ledger vouches for it
    assert p.read_text() == "two"


def test_remove_output_of_a_missing_file_says_nothing_went_R2229(tmp_path):
    assert remove_output(tmp_path / "never-written.txt", force=True) is False
    p = tmp_path / "x.txt"
    write_output(p, "x")
    assert remove_output(p) is True and not p.exists()
