"""A real two-node Ray cluster on this machine loses its second node in the middle of a study.

`LocalCluster` starts ``ray start --head`` and a second ``ray start --address`` node, each with one CPU
and a 100 MB object store, on loopback addresses only (Ray maps 127.0.0.1 itself to the machine's
network address for a multi-node cluster, so the head is 127.0.0.2 and the second node 127.0.0.3, both
in 127.0.0.0/8), with a token of its own, its own temp folder and free ports; every process it started
is found by a marker in its environment and ended on exit, whatever happened. The test runs
``pgmj study --quick --backend ray --ray-address ...`` at the tiny budget of tests/test_study.py, SIGKILLs
the second node's raylet while one of that node's workers is evaluating a run's final policy (its
final checkpoint written, its summary.json not yet: the widest window of a run at the study's budgets),
and requires the study to finish on the head node with every run's metrics, summary and evaluations
identical to the same runs on the local backend. The fast tests below pin what that retry relies on:
a killed writer's lock is free at once, and a run folder left half-written is finished or redone.
"""

import csv
import importlib.util
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

import pgmj
from pgmj.study import study
from pgmj.training import pool
from pgmj.training.config import TrainConfig
from pgmj.training.files import RunLock
from pgmj.training.loop import train_seeds

needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                               reason="ray is not installed (pip install 'pgmj[ray]')")
linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to find processes")

HEAD_IP, WORKER_IP = "127.0.0.2", "127.0.0.3"
RAY = [sys.executable, "-c", "import sys; from ray.scripts.scripts import main; sys.exit(main())"]
ROOT = Path(pgmj.__file__).resolve().parents[1]  # the checkout whose pgmj the Ray workers must import
STARTED = "Ray runtime started."


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class LocalCluster:
    """A head node and a second node on this machine; ``with LocalCluster(tmp) as cluster:`` ... torn down on exit."""

    def __init__(self, folder: Path, timeout: float = 120.0):
        self.folder, self.timeout = Path(folder), timeout
        self.marker = f"PGMJ_RAY_TEST_{secrets.token_hex(6)}"
        self.port = free_port()
        self.address = f"{HEAD_IP}:{self.port}"
        self.temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # Ray's socket paths must stay short
        self.token = self.folder / "auth_token"
        self.starters = []

    def env(self, node=None) -> dict:
        """The environment of Ray's processes (node: which one, by the marker) and of its drivers."""
        env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
        env.update(RAY_AUTH_TOKEN_PATH=str(self.token), RAY_USAGE_STATS_ENABLED="0",
                   PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
        if node is not None:
            env[self.marker] = node
        return env

    def _start(self, node: str, arguments: list):
        ports = ["--node-manager-port", "--object-manager-port", "--metrics-export-port", "--runtime-env-agent-port",
                 "--dashboard-agent-listen-port", "--dashboard-agent-grpc-port", "--min-worker-port"]
        command = RAY + ["start", *arguments, "--num-cpus", "1", "--object-store-memory", "100000000",
                         "--disable-usage-stats", "--block", "--max-worker-port", "0"]
        for flag in ports:
            command += [flag, str(free_port())]
        log = self.folder / f"{node}.log"
        with open(log, "w") as output:
            self.starters.append(subprocess.Popen(command, env=self.env(node), stdout=output, stderr=subprocess.STDOUT,
                                                  stdin=subprocess.DEVNULL, start_new_session=True))
        deadline = time.monotonic() + self.timeout
        while STARTED not in log.read_text():
            if self.starters[-1].poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"ray start ({node}) did not start:\n{log.read_text()[-3000:]}")
            time.sleep(0.2)

    def __enter__(self):
        self.folder.mkdir(parents=True, exist_ok=True)
        self.token.write_text(secrets.token_hex(32))
        try:
            self._start("head", ["--head", "--port", str(self.port), "--node-ip-address", HEAD_IP,
                                 "--include-dashboard", "false", "--ray-client-server-port", str(free_port()),
                                 "--temp-dir", str(self.temp)])
            self._start("worker", ["--address", self.address, "--node-ip-address", WORKER_IP])
        except BaseException:
            self.close()
            raise
        return self

    def processes(self, node: str) -> dict:
        """{pid: command name} of the live processes of `node` ("head" or "worker")."""
        found, wanted = {}, f"{self.marker}={node}".encode()
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                if wanted in (entry / "environ").read_bytes().split(b"\0"):
                    found[int(entry.name)] = (entry / "comm").read_text().strip()
            except OSError:  # gone meanwhile, or not ours
                continue
        return found

    def kill_raylet(self, node: str = "worker") -> int:
        (pid,) = [pid for pid, name in self.processes(node).items() if name == "raylet"]
        os.kill(pid, signal.SIGKILL)
        return pid

    def close(self):
        """SIGTERM to each `ray start` and its session, then SIGKILL to whatever of ours is left; the folders go."""
        for starter in self.starters:
            try:
                os.killpg(starter.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and (self.processes("head") or self.processes("worker")):
            time.sleep(0.2)
        for node in ("head", "worker"):
            for pid in self.processes(node):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        for starter in self.starters:
            starter.wait(timeout=30)
        shutil.rmtree(self.temp, ignore_errors=True)

    def __exit__(self, *exc):
        self.close()


def evaluating(out: Path, pids) -> Path | None:
    """A run folder under `out` whose ``.lock`` one of `pids` holds open (read from /proc, taking no lock) and
    whose final checkpoint is written but not its summary.json: its final policy under evaluation."""
    for pid in pids:
        try:
            targets = [os.readlink(fd) for fd in Path(f"/proc/{pid}/fd").iterdir()]
        except OSError:
            continue
        for target in targets:
            folder = Path(target).parent
            if target.endswith("/.lock") and target.startswith(str(out)) and (folder / "checkpoint.pt").is_file() \
                    and not (folder / "summary.json").is_file():
                return folder
    return None


# `pgmj study --quick`, its budget replaced by the tiny one of tests/test_study.py (one home for it)
DRIVER = f"""
import sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
import pgmj.study, test_study
pgmj.study.QUICK = test_study.TINY
from pgmj.cli import main
sys.exit(main(sys.argv[1:]))
"""


def run_rows(folder: Path, name: str) -> list[dict]:
    """A run file's rows without its wall-clock columns (they are the only ones that differ between runs)."""
    with open(folder / name, newline="") as file:
        return [{k: v for k, v in row.items() if not k.startswith("wall_time")} for row in csv.DictReader(file)]


def summary(folder: Path) -> dict:
    return {k: v for k, v in json.loads((folder / "summary.json").read_text()).items() if not k.startswith("wall_time")}


@pytest.mark.slow
@needs_ray
@linux
def test_a_study_finishes_on_the_head_node_when_the_second_node_dies(tmp_path):
    from test_study import TINY

    out = tmp_path / "study"
    began = time.monotonic()
    with LocalCluster(tmp_path / "cluster") as cluster:
        started = time.monotonic() - began
        log = tmp_path / "study.log"
        with open(log, "w") as output:
            driver = subprocess.Popen([sys.executable, "-c", DRIVER, "study", "--quick", "--backend", "ray",
                                       "--ray-address", cluster.address, "--workers", "2", "--out", str(out)],
                                      env=cluster.env(), stdout=output, stderr=subprocess.STDOUT, cwd=tmp_path,
                                      stdin=subprocess.DEVNULL)
        try:
            interrupted, deadline = None, time.monotonic() + 600
            while interrupted is None and driver.poll() is None and time.monotonic() < deadline:
                interrupted = evaluating(out, cluster.processes("worker"))
                time.sleep(0.05)
            assert interrupted is not None, f"no run was evaluated on the second node:\n{log.read_text()[-3000:]}"
            killed, killed_at = cluster.kill_raylet("worker"), time.monotonic()
            while cluster.processes("worker") and time.monotonic() < killed_at + 120:
                time.sleep(0.05)
            emptied = time.monotonic() - killed_at
            status = driver.wait(timeout=900)
        finally:
            if driver.poll() is None:
                driver.kill()
                driver.wait()
        studied = time.monotonic() - began
        left = cluster.processes("worker")
    text = log.read_text()
    print(f"\ncluster up in {started:.1f} s; raylet {killed} of the second node SIGKILLed at {killed_at - began:.1f} s,"
          f" while it evaluated {interrupted.relative_to(out)}; its node's last process gone {emptied:.1f} s later;"
          f" study done at {studied:.1f} s")
    assert not left, f"the second node's processes outlived its raylet: {left}"
    assert status == 0, text[-4000:]
    assert "FAILED" not in (out / "report.md").read_text()

    # The same runs on the local backend, by the study's own sections.
    local = tmp_path / "local"
    study.training_section(local, TINY, 1, "local", 1, None)
    study.transfer_section(local, TINY, 1, "local", 1, None)
    folders = sorted(p.parent.relative_to(local) for p in local.glob("runs/**/summary.json"))
    assert interrupted.relative_to(out) in folders
    assert sorted(p.parent.relative_to(out) for p in out.glob("runs/**/summary.json")) == folders
    for folder in folders:
        for name in ("metrics.csv", "evaluation.csv"):
            assert run_rows(out / folder, name) == run_rows(local / folder, name), (folder, name)
        assert summary(out / folder) == summary(local / folder), folder
    print(f"{len(folders)} runs identical to the local backend's; the whole test took {time.monotonic() - began:.1f} s")


HOLD = "import sys, time; from pgmj.training.files import RunLock; lock = RunLock(sys.argv[1]); lock.__enter__(); print(flush=True); time.sleep(60)"


@linux
def test_a_lock_held_by_a_killed_process_is_free_at_once(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path)], stdout=subprocess.PIPE,
                              env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        holder.stdout.readline()  # it holds the lock
        with pytest.raises(FileExistsError, match=f"pid {holder.pid}"):
            RunLock(tmp_path).__enter__()
        assert pool.wait_for_dead_writers([tmp_path], timeout=0.3, poll=0.1) == [tmp_path]
    finally:
        holder.kill()
        holder.wait()
    began = time.monotonic()
    assert pool.wait_for_dead_writers([tmp_path, tmp_path / "never-started"]) == []
    assert time.monotonic() - began < 1.0 and not (tmp_path / "never-started").exists()
    with RunLock(tmp_path):  # the dead holder's pid is still in the file; the lock is free all the same
        pass


def tiny(seed=0):
    return TrainConfig(task="cartpole/balance_v0", agent="linear-reinforce", seed=seed, episodes=3)


def test_a_run_killed_after_its_final_checkpoint_is_finished_as_it_would_have_been(tmp_path):
    """The window of `evaluating`: the final checkpoint written, its evaluation and summary.json not."""
    (whole,) = train_seeds([(tiny(), tmp_path / "whole")], progress=False, evaluate_checkpoints=True)
    cut = tmp_path / "cut"
    shutil.copytree(tmp_path / "whole", cut)
    (cut / "summary.json").unlink()
    (cut / "evaluation.csv").unlink()
    (again,) = train_seeds([(tiny(), cut)], progress=False, evaluate_checkpoints=True)
    assert again == whole and summary(cut) == summary(tmp_path / "whole")
    assert run_rows(cut, "evaluation.csv") == run_rows(tmp_path / "whole", "evaluation.csv")


def test_a_write_killed_before_config_json_landed_leaves_a_folder_that_is_trained(tmp_path):
    (whole,) = train_seeds([(tiny(), tmp_path / "whole")], progress=False)
    (tmp_path / "cut").mkdir()
    (tmp_path / "cut" / ".lock").write_text("12345")
    (tmp_path / "cut" / ".config.json.k1l2m3.tmp").write_text('{"config": {"ta')
    (again,) = train_seeds([(tiny(), tmp_path / "cut")], progress=False)
    assert not isinstance(again, Exception), again
    assert run_rows(tmp_path / "cut", "metrics.csv") == run_rows(tmp_path / "whole", "metrics.csv")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("not a run")
    (refused,) = train_seeds([(tiny(), tmp_path / "other")], progress=False)
    assert isinstance(refused, FileExistsError) and "not an empty folder" in str(refused)
