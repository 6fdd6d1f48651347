"""Two processes writing one output folder: the second is refused, a dead holder's lock is taken over.

Issue 17 item 14. Before: a second ``radiometry run`` into a folder another
run was writing called the first one's live staging folder "interrupted" and
deleted it; the first then exited 2 on a vanished temporary file and left a
stray ``.tmp`` in the finished folder. Every case uses real processes: one
holds the folder (or dies holding it), the other is the real command.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import radiometry
from radiometry.io import LOCK_NAME, lock_folder

ROOT = Path(radiometry.__file__).resolve().parents[1]  # the code under test, also in subprocesses
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}

# Holds FOLDER, as a run does, with a live staging folder in it, until its stdin closes.
HOLDER = textwrap.dedent("""\
    import sys
    from pathlib import Path
    from radiometry.io import lock_folder
    out = Path(sys.argv[1])
    with lock_folder(out):
        (out / ".lobes.partial").mkdir(parents=True)
        (out / ".lobes.partial" / "figure.png").write_bytes(b"half-written")
        print("held", flush=True)
        sys.stdin.read()
""")


def _holder(folder: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], env=ENV, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert proc.stdout.readline() == "held\n"
    return proc


def _cli(argv, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "radiometry.cli", *argv], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture
def table(tmp_path):
    """A small measurement table for ``fit``."""
    rows = ["theta_o,phi_o,theta_i,phi_i,f_r"] + [f"{t},0,30,0,{0.25 + 0.001 * t}" for t in range(0, 80, 10)]
    (tmp_path / "m.csv").write_text("\n".join(rows) + "\n")
    return tmp_path / "m.csv"


@pytest.mark.parametrize("argv", [
    ["run", "lobes", "--quick", "--out", "out"],
    ["report", "--quick", "--out", "out"],
    ["fit", "m.csv", "--model", "lambert", "--walkers", "8", "--steps", "20", "--out", "out"],
])
def test_a_second_writer_is_refused_naming_the_holder(tmp_path, table, argv):
    holder = _holder(tmp_path / "out")
    try:
        proc = _cli(argv, tmp_path)
        assert proc.returncode == 4, proc.stderr
        lines = proc.stderr.splitlines()
        assert len(lines) == 1
        assert lines[0].startswith(f"radiometry {argv[0]}: error: output folder out is in use by another "
                                   f"radiometry process (pid {holder.pid} on ")
        assert lines[0].endswith("; wait for it to finish or choose another output folder")
        # The holder's live staging folder is untouched.
        assert (tmp_path / "out" / ".lobes.partial" / "figure.png").read_bytes() == b"half-written"
    finally:
        holder.stdin.close()
        assert holder.wait(timeout=60) == 0
    # Released on exit: the lock file is gone and the folder can be taken at once.
    assert not (tmp_path / "out" / LOCK_NAME).exists()
    assert not list((tmp_path / "out").rglob("*.tmp"))
    with lock_folder(tmp_path / "out"):
        pass


def test_a_dead_holders_lock_is_taken_over_with_a_note(tmp_path, table):
    holder = _holder(tmp_path / "out")
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait(timeout=60)
    left = (tmp_path / "out" / LOCK_NAME).read_text()
    assert left.startswith(f"pid {holder.pid} on ")
    proc = _cli(["fit", "m.csv", "--model", "lambert", "--walkers", "8", "--steps", "20", "--out", "out"],
                tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"note: took over the lock of out left by {left.strip()}, which exited without releasing it" \
        in proc.stderr.splitlines()
    assert (tmp_path / "out" / "fit.json").is_file() and not (tmp_path / "out" / LOCK_NAME).exists()


def test_the_lock_is_reentrant_and_exclusive_across_processes(tmp_path):
    with lock_folder(tmp_path / "out"):
        with lock_folder(tmp_path / "out"):  # run_report holds it around each run_experiment
            pass
        assert (tmp_path / "out" / LOCK_NAME).read_text().startswith(f"pid {os.getpid()} on ")
        probe = subprocess.run([sys.executable, "-c", "import sys\nfrom radiometry.io import lock_folder\n"
                                "with lock_folder(sys.argv[1]):\n    pass\n", str(tmp_path / "out")],
                               env=ENV, capture_output=True, text=True, timeout=120)
        assert probe.returncode != 0 and f"(pid {os.getpid()} on " in probe.stderr
    assert not (tmp_path / "out" / LOCK_NAME).exists()


def test_two_writers_of_one_file_leave_one_whole_file_and_no_temporary(tmp_path):
    # render/gonio --out write one file through a private temporary and a rename: no lock
    # is needed, and none may be left behind. Each process writes its own 1 MiB pattern 50 times.
    code = ("import sys\nfrom radiometry.io import write_bytes\n"
            "for _ in range(50):\n    write_bytes(sys.argv[1], sys.argv[2].encode() * (1 << 20))\n")
    target = tmp_path / "image.npy"
    procs = [subprocess.Popen([sys.executable, "-c", code, str(target), tag], env=ENV) for tag in "ab"]
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    data = target.read_bytes()
    assert data in (b"a" * (1 << 20), b"b" * (1 << 20))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["image.npy"]

