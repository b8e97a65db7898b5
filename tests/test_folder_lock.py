"""One process writes a results folder at a time: a second command on it is a one-line error, not a mix.

The holder here is a real second process (the lock is the system's, per process), which takes the lock,
says so, and waits; the tests then try the folder from this process, through the library and the CLI.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from tsigl.runfolder import LOCK_FILE, FolderInUse, ResultsFolder, holding, in_use

HOLDER = textwrap.dedent("""
    import sys, time
    from tsigl.runfolder import holding
    with holding(sys.argv[1], "tsigl stress"):
        print("held", flush=True)
        sys.stdin.readline()  # until the test closes our stdin
""")


@pytest.fixture
def held(tmp_path):
    """A folder held by another process for the test's duration."""
    folder = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                         text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        yield folder
    finally:
        p.stdin.close()
        p.wait(timeout=30)


def test_a_folder_another_process_writes_is_refused_naming_it(held):
    holder = in_use(held)
    assert holder is not None and holder.startswith("tsigl stress (pid ")
    with pytest.raises(FolderInUse, match=r"is being written by tsigl stress \(pid \d+\); wait for it to end"):
        with holding(held, "tsigl train"):
            pass
    with pytest.raises(FolderInUse, match="is being written by tsigl stress"):
        ResultsFolder(held, "eval", {"a": 1}, resume=True)  # refused before anything is read or written
    assert sorted(p.name for p in held.iterdir()) == [LOCK_FILE]  # nothing written beside the lock


def test_the_cli_says_so_in_one_line(held, tsigl_cli):
    code, out, err = tsigl_cli("stress", "--objects", "cube", "--envs", "2", "--steps", "2", "--threads", "1",
                               "--no-progress", "--no-forensics", "--out", str(held), "--resume")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("error: ") and "is being written by tsigl stress" in err
    code, _, err = tsigl_cli("train", "--envs", "2", "--steps", "16", "--out", str(held), "--set", "threads=1")
    assert code == 2 and "is being written by tsigl stress" in err and not (held / "config.json").exists()


def test_the_lock_goes_with_the_process_and_is_reentrant_inside_one(tmp_path):
    folder = tmp_path / "run"
    # a holder that ends (killed or done) leaves the file and no lock
    subprocess.run([sys.executable, "-c", "import sys; from tsigl.runfolder import holding\n"
                    "with holding(sys.argv[1], 'tsigl train'): pass", str(folder)], check=True, timeout=60)
    assert (folder / LOCK_FILE).is_file() and in_use(folder) is None
    with holding(folder, "tsigl experiment x"):
        with holding(folder, "tsigl train"):  # an experiment's own run in its folder: the same process
            assert in_use(folder) is None
        assert "tsigl experiment x" in (folder / LOCK_FILE).read_text()
    # released: another process takes it
    subprocess.run([sys.executable, "-c", "import sys; from tsigl.runfolder import holding\n"
                    "with holding(sys.argv[1], 'tsigl eval'): pass", str(folder)], check=True, timeout=60)


def test_results_folder_holds_from_start_to_finish(tmp_path):
    folder = tmp_path / "st"
    rf = ResultsFolder(folder, "stress", {"a": 1})
    rf.start()
    probe = ("import sys; from tsigl.runfolder import in_use\n"
             "print(in_use(sys.argv[1]))")
    during = subprocess.run([sys.executable, "-c", probe, str(folder)], capture_output=True, text=True, timeout=60)
    assert during.stdout.strip().startswith("tsigl stress (pid ")
    rf.finish({"done": True})
    after = subprocess.run([sys.executable, "-c", probe, str(folder)], capture_output=True, text=True, timeout=60)
    assert after.stdout.strip() == "None"
