"""Run files: atomic writes under unique temp names, the folder fsynced, and a run folder's lock."""

import os
import stat
import subprocess
import sys
import textwrap
import threading

import pytest

from pgmj.training import files


def test_atomic_write_replaces_whole_files_and_leaves_no_temp(tmp_path):
    target = tmp_path / "config.json"
    files.atomic_write_text(target, "first")
    files.atomic_write_text(target, "second")
    assert target.read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.json"]
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~files._umask()


def test_concurrent_writers_use_distinct_temp_names(tmp_path):
    target = tmp_path / "metrics.csv"
    payloads = [str(i) * 100_000 for i in range(8)]
    threads = [threading.Thread(target=files.atomic_write_text, args=(target, text)) for text in payloads]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert target.read_text() in payloads  # one whole payload, never a mix
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.csv"]


def test_a_failed_write_leaves_the_old_file_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "policy.pt"
    files.atomic_write_bytes(target, b"old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        files.atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["policy.pt"]


def test_the_folder_is_fsynced_after_the_rename(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(os.path.realpath(f"/proc/self/fd/{fd}")),
                                                 real_fsync(fd)))
    files.atomic_write_text(tmp_path / "a.txt", "x")
    assert synced[-1] == os.path.realpath(tmp_path)


def test_a_second_process_is_refused_the_run_folder(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        from pgmj.training.files import RunLock
        with RunLock({str(tmp_path)!r}):
            print("locked", flush=True)
            time.sleep(30)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(FileExistsError, match=f"another process \\(pid {holder.pid}\\)"):
            with files.RunLock(tmp_path):
                pass
    finally:
        holder.kill()
        holder.wait()
    with files.RunLock(tmp_path):  # a dead holder's flock is gone with it
        pass


def test_a_failed_write_names_the_target_not_its_temp_file(tmp_path, monkeypatch):
    real_fdopen = os.fdopen

    class Full:
        def __init__(self, file):
            self.file = file

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.file.close()

        def write(self, data):
            raise OSError(28, "No space left on device")  # write() on a full disk names no file

    monkeypatch.setattr(os, "fdopen", lambda fd, mode="r": Full(real_fdopen(fd, mode)))
    with pytest.raises(OSError) as error:
        files.atomic_write_text(tmp_path / "summary.json", "{}")
    assert error.value.errno == 28 and error.value.filename == str(tmp_path / "summary.json")
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    (tmp_path / "policy.pt").mkdir()  # a folder where the file belongs: IsADirectoryError, naming it
    with pytest.raises(IsADirectoryError) as error:
        files.atomic_write_bytes(tmp_path / "policy.pt", b"x")
    assert error.value.filename == str(tmp_path / "policy.pt") and [p.name for p in tmp_path.iterdir()] == ["policy.pt"]


def test_stale_temp_files_of_the_run_files_are_removed_and_nothing_else(tmp_path):
    stale = [tmp_path / ".checkpoint.pt.abc123.tmp", tmp_path / ".metrics.csv.x.tmp"]
    kept = [tmp_path / "checkpoint.pt", tmp_path / ".notes.txt.y.tmp", tmp_path / ".checkpoint.pt.partial"]
    for path in stale + kept:
        path.write_text("x")
    assert sorted(files.remove_stale_temp_files(tmp_path, ["checkpoint.pt", "metrics.csv"])) == sorted(stale)
    assert sorted(p for p in tmp_path.iterdir()) == sorted(kept)


def test_a_pgmj_file_that_is_a_folder_or_unreadable_is_one_sentence(tmp_path):
    (tmp_path / "policy.pt").mkdir()
    with pytest.raises(ValueError, match="is a folder, not a pgmj file"):
        files.load_pgmj_file(tmp_path / "policy.pt", "pgmj-policy")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        files.load_pgmj_file(tmp_path / "missing.pt", "pgmj-policy")
