"""A Ray study survives what clusters do to it: on a cluster of three nodes on this machine
(ray.cluster_utils.Cluster: a head and two worker nodes of one CPU each) Ctrl-C stops the study,
the rerun continues it and loses a worker node mid-job at no cost, a third run does nothing, and
losing the head ends a study with one line; on a local Ray instance, so does losing this
machine's raylet. Every study is the `tiny`
preset run by the real `spotbench study --executor ray [--ray-address ...]` (tests/procs.py).
Slow: each Ray start takes seconds, and each study about half a minute on 2 cores."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from procs import alive, check_finished, cli, files, interrupt, lock_holders, of_session, start, wait_for

from spotbench.interrupt import descendants

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.slow
RERUN_MESSAGE = "the study stopped: rerun the same command to resume it (finished runs are kept)"


def _study(study: Path, *extra: str) -> list[str]:
    return cli("study", "--preset", "tiny", "--out", str(study), "--no-report", "--executor", "ray", *extra)


def _training(study: Path, count: int = 1) -> bool:
    """At least `count` runs mid-training (a checkpoint, not finished, their job holding the lock)."""
    busy = [
        r
        for r in study.glob("runs/*/*/*")
        if (r / "checkpoint" / "state.json").is_file() and "finished" not in (r / "status.json").read_text()
    ]
    return len(busy) >= count and len(lock_holders(study)) >= count


def _last_line(err: str) -> str:
    return err.strip().splitlines()[-1]


def test_a_lost_local_raylet_ends_the_study_in_one_line(tmp_path):
    study = tmp_path / "study"
    proc = start(_study(study, "--steps", "4k"), tmp_path)
    wait_for(lambda: _training(study), proc, timeout=240)
    raylet = next(
        pid
        for pid in descendants([proc.pid])
        if b"/raylet/raylet" in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
    )
    tree = [proc.pid, *descendants([proc.pid])]
    os.kill(raylet, signal.SIGKILL)  # as the OS kills it (or its dashboard agent, which takes it along)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert _last_line(err).startswith("spotbench: error: the Ray raylet of this machine died (LocalRayletDiedError")
    assert _last_line(err).endswith(RERUN_MESSAGE) and "Traceback" not in err, err
    time.sleep(1)
    assert not alive(tree) and not of_session(proc.pid), "the local Ray instance was left running"


@pytest.fixture(scope="module")
def cluster():
    from ray._private import ray_constants
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    for _ in range(2):
        c.add_node(num_cpus=1)
    c.wait_for_nodes()
    c.raylet_of = lambda node: node.all_processes[ray_constants.PROCESS_TYPE_RAYLET][0].process.pid
    yield c
    ours = [p for p in descendants([os.getpid()]) if b"ray" in Path(f"/proc/{p}/cmdline").read_bytes()[:300]]
    for node in list(c.worker_nodes):
        c.remove_node(node, allow_graceful=False)
    c.shutdown()  # also forgets the cluster's address, which a later ray.init() would otherwise join
    for pid in alive(ours):  # what a lost head leaves behind (its nodes' agents)
        os.kill(pid, signal.SIGKILL)


def _node_running_a_job(cluster, study: Path):
    """A worker node (not the head) whose raylet runs one of the study's jobs mid-training."""
    raylets = {cluster.raylet_of(n): n for n in cluster.worker_nodes}
    for run in study.glob("runs/*/*/*"):
        if not (run / "checkpoint" / "state.json").is_file() or "finished" in (run / "status.json").read_text():
            continue
        for pid in lock_holders(run):
            node = next((raylets[p] for p in raylets if pid in descendants([p])), None)
            if node is not None:
                return node
    return None


def test_ctrl_c_stops_a_ray_study_a_rerun_survives_a_lost_node_and_a_third_run_does_nothing(cluster, tmp_path):
    study = tmp_path / "study"
    command = _study(study, "--steps", "2k", "--ray-address", cluster.address)

    # Ctrl-C: the driver stops at once and the cluster's workers drop the study's jobs.
    proc = start(command, tmp_path)
    wait_for(lambda: _training(study, 2), proc, timeout=240)
    took, out, err, left = interrupt(proc, timeout=30)
    assert proc.returncode == 130, err
    assert _last_line(err) == "spotbench: interrupted" and "Traceback" not in err, err
    assert took < 30 and not left, f"{left} still running after {took:.1f} s"
    deadline = time.time() + 15  # the cancelled tasks stop on the cluster's workers
    while lock_holders(study) and time.time() < deadline:
        time.sleep(0.2)
    assert not lock_holders(study), "a cancelled job still runs on the cluster"
    reported = out

    # The rerun continues, and loses a worker node while that node runs one of its jobs.
    rerun = start(command, tmp_path)
    node = wait_for(lambda: _node_running_a_job(cluster, study), rerun, timeout=240)
    cluster.remove_node(node, allow_graceful=False)  # the whole node: its raylet, workers and agents
    out, err = rerun.communicate(timeout=600)
    cluster.add_node(num_cpus=1)  # three nodes again, for the test after this one
    assert rerun.returncode == 0, err
    jobs = ("open-loop flat-contact", *(f"{a} flat-contact seed {s}" for a in ("ars", "ppo") for s in (0, 1)))
    for job in jobs:  # each job finished exactly once over the two runs, though one ran twice in the second
        done_before = f"{job}: done ->" in reported
        assert (reported + out).count(f"{job}: done ->") == 1, reported + out
        assert (f"{job}: already done" in out) == done_before, out
    check_finished(study)
    before = files(study)

    third = start(command, tmp_path)
    out, err = third.communicate(timeout=300)
    assert third.returncode == 0, err
    assert out.count("already done") == 5 and ": done ->" not in out, out
    assert files(study) == before, "the third run rewrote something"


def test_a_lost_head_ends_the_study_in_one_line(cluster, tmp_path):
    """Last: the cluster does not survive it."""
    study = tmp_path / "study"
    proc = start(_study(study, "--steps", "4k", "--ray-address", cluster.address), tmp_path)
    wait_for(lambda: _training(study), proc, timeout=240)
    removed = time.time()
    cluster.remove_node(cluster.head_node, allow_graceful=False)
    out, err = proc.communicate(timeout=120)
    took = time.time() - removed
    assert proc.returncode == 2, err
    assert _last_line(err).startswith("spotbench: error: the head of the Ray cluster is gone (its GCS at")
    assert _last_line(err).endswith(RERUN_MESSAGE) and "Traceback" not in err, err
    assert took < 60, f"{took:.0f} s: Ray's own driver ends the process at 60 s"
