"""Atomic outputs: whole or nothing, for one file and for a command's set of them; normal
permissions; stale temp files of killed processes removed; interrupts told as they happened."""

import os
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from contactlearn import fileio
from contactlearn.errors import OutputError
from contactlearn.fileio import (
    TEMP_MARK,
    atomic_output,
    check_output_folder,
    check_output_path,
    output_transaction,
    remove_stale_temps,
    write_text_atomic,
)


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def mode(path):
    return stat.S_IMODE(path.stat().st_mode)


def test_a_written_file_has_the_permissions_the_umask_gives(tmp_path, umask_022):
    write_text_atomic(tmp_path / "model.json", "{}")
    assert mode(tmp_path / "model.json") == 0o644
    os.umask(0o077)
    write_text_atomic(tmp_path / "private.json", "{}")
    assert mode(tmp_path / "private.json") == 0o600


def test_a_replaced_file_keeps_its_mode(tmp_path, umask_022):
    path = tmp_path / "report.csv"
    path.write_text("old")
    path.chmod(0o664)
    write_text_atomic(path, "new")
    assert (path.read_text(), mode(path)) == ("new", 0o664)


def test_a_failed_write_leaves_the_old_file_and_no_temp(tmp_path):
    path = tmp_path / "m.json"
    path.write_text("old")
    with pytest.raises(RuntimeError), atomic_output(path) as temp:
        temp.write_text("half")
        raise RuntimeError
    assert path.read_text() == "old" and os.listdir(tmp_path) == ["m.json"]


def test_the_temp_file_keeps_the_suffix_so_writers_infer_the_format(tmp_path):
    with atomic_output(tmp_path / "fig.png") as temp:
        assert temp.suffix == ".png" and temp.name.startswith(".fig.png" + TEMP_MARK)
        temp.write_bytes(b"x")


def test_a_transaction_writes_all_or_nothing(tmp_path):
    with pytest.raises(KeyError), output_transaction():
        write_text_atomic(tmp_path / "a.txt", "a")
        write_text_atomic(tmp_path / "b.txt", "b")
        assert not (tmp_path / "a.txt").exists()  # staged, not yet in place
        raise KeyError
    assert os.listdir(tmp_path) == []
    with output_transaction() as transaction:
        write_text_atomic(tmp_path / "a.txt", "a")
        write_text_atomic(tmp_path / "b.txt", "b")
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.txt"]
    assert [p.resolve() for p in transaction.committed] == [tmp_path / "a.txt", tmp_path / "b.txt"]


def test_a_new_folder_appears_whole(tmp_path, umask_022):
    out = tmp_path / "out" / "run"
    with output_transaction():
        write_text_atomic(out / "demo.csv", "t\n")
        write_text_atomic(out / "figures" / "seg.png", "png")
        assert not (tmp_path / "out").exists()
        (hidden,) = os.listdir(tmp_path)
        assert hidden.startswith(".out" + TEMP_MARK)
    assert (out / "demo.csv").read_text() == "t\n" and (out / "figures" / "seg.png").exists()
    assert mode(tmp_path / "out") == 0o755 and mode(out / "demo.csv") == 0o644
    assert os.listdir(tmp_path) == ["out"]


def test_nested_transactions_join_the_outer_one(tmp_path):
    with pytest.raises(ValueError), output_transaction():
        with output_transaction():
            write_text_atomic(tmp_path / "a.txt", "a")
        raise ValueError
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("case", ["folder", "parent is a file"])
def test_bad_places_to_write_are_one_line_errors(tmp_path, case):
    (tmp_path / "file").write_text("")
    target = tmp_path if case == "folder" else tmp_path / "file" / "m.json"
    expected = "is a folder, expected a file name" if case == "folder" else "file is not a folder"
    with pytest.raises(OutputError, match=f"^-o {target}: .*{expected}"):
        check_output_path(target, flag="-o")
    with pytest.raises(OutputError, match=expected):
        write_text_atomic(target, "x")


def test_a_folder_without_write_permission_is_refused(tmp_path, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    if os.geteuid() == 0:  # root may write anywhere: let the check see what a user would
        monkeypatch.setattr(fileio.os, "access", lambda path, _mode: Path(path) != locked)
    with pytest.raises(OutputError, match="cannot write in .*locked .permission denied"):
        write_text_atomic(locked / "sub" / "m.json", "x")


def test_an_output_folder_must_not_be_a_file(tmp_path):
    (tmp_path / "plots").write_text("")
    with pytest.raises(OutputError, match="--plot .*plots: is a file, expected a folder"):
        check_output_folder(tmp_path / "plots", flag="--plot")
    assert check_output_folder(tmp_path / "new" / "plots") == tmp_path / "new" / "plots"


@pytest.mark.parametrize("where", ["name", "parent"])
def test_a_name_too_long_for_the_file_system_is_refused(tmp_path, where):
    long = "9" * 300  # Linux file systems hold 255 bytes a name
    path = tmp_path / long if where == "name" else tmp_path / long / "m.json"
    with pytest.raises(OutputError, match=r"-o .*9(/m.json)?: cannot write there \(File name too long\)"):
        check_output_path(path, flag="-o")
    with pytest.raises(OutputError, match=r"--plot .*9: cannot write there \(File name too long\)"):
        check_output_folder(tmp_path / long, flag="--plot")
    with pytest.raises(OutputError, match="File name too long"):
        write_text_atomic(path, "x")
    assert os.listdir(tmp_path) == []


def test_an_error_while_writing_names_the_file(tmp_path):
    with pytest.raises(OutputError, match=r"m\.json: cannot write \(No space left on device\)"):
        with atomic_output(tmp_path / "m.json"):
            raise OSError(28, "No space left on device")
    assert os.listdir(tmp_path) == []


def _dead_pid():
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_temp_files_of_dead_processes_are_removed_on_the_next_write(tmp_path):
    dead = tmp_path / f".m.json{TEMP_MARK}{_dead_pid()}-0123abcd.json"
    dead_folder = tmp_path / f".out{TEMP_MARK}{_dead_pid()}-00ff"
    alive = tmp_path / f".m.json{TEMP_MARK}{os.getppid()}-0123abcd.json"
    dead.write_text("half")
    dead_folder.mkdir()
    alive.write_text("being written")
    (tmp_path / ".unrelated.cltmp-notours").write_text("")
    write_text_atomic(tmp_path / "other.txt", "x")
    assert not dead.exists() and not dead_folder.exists()
    assert alive.exists() and (tmp_path / ".unrelated.cltmp-notours").exists()
    old = os.stat(alive).st_mtime - fileio.STALE_AFTER_S - 1
    os.utime(alive, (old, old))
    assert remove_stale_temps(tmp_path) == [alive]


def test_a_process_killed_mid_write_leaves_a_temp_that_the_next_write_removes(tmp_path):
    script = textwrap.dedent(f"""
        import os, signal
        from contactlearn.fileio import atomic_output
        with atomic_output({str(tmp_path / "m.json")!r}) as temp:
            temp.write_text("half")
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    killed = subprocess.run([sys.executable, "-c", script], env=env, check=False)
    assert killed.returncode == -signal.SIGKILL
    (left,) = os.listdir(tmp_path)
    assert TEMP_MARK in left
    write_text_atomic(tmp_path / "m.json", "whole")
    assert os.listdir(tmp_path) == ["m.json"] and (tmp_path / "m.json").read_text() == "whole"


def test_an_interrupt_during_the_renames_is_held_until_all_are_done(tmp_path, monkeypatch):
    real_replace = os.replace

    def replace_and_interrupt(src, dst):
        real_replace(src, dst)
        signal.raise_signal(signal.SIGINT)  # to this thread, handled before it returns

    monkeypatch.setattr(fileio.os, "replace", replace_and_interrupt)
    with pytest.raises(KeyboardInterrupt), output_transaction() as transaction:
        write_text_atomic(tmp_path / "a.txt", "a")
        write_text_atomic(tmp_path / "b.txt", "b")
    assert [p.resolve() for p in transaction.committed] == [tmp_path / "a.txt", tmp_path / "b.txt"]
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.txt"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
