"""kinskel batch on Dask: a LocalCluster, a real `dask scheduler` + `dask worker` cluster joined with
--scheduler, workers killed mid-task, an input that kills every worker, Ctrl-C, an unreachable
scheduler, and the batch without Dask. Every cluster listens on 127.0.0.1 only, on ports the OS picks."""

import importlib.util
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import kinskel
from kinskel import synth
from kinskel.cli import main
from kinskel.commands.batch import TEST_KILL_VARIABLE
from kinskel.commands._cluster import WORKER_DIED
from kinskel.exchange import npz
from test_batch import read_rows, skeleton_docs

distributed = pytest.importorskip("distributed", reason="the 'dask' extra is not installed")

SRC = str(Path(kinskel.__file__).resolve().parents[1])
CRASH = "crash"  # the input name whose task kills its worker (TEST_KILL_VARIABLE)
FILES = ("deviation.ply", "fields.npz", "segments.obj", "segments.ply", "skeleton.json")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Four small generated animations in good/, crash/crash.npz (a good animation too) and
    big/big.npz (one that takes a while, to be killed in the middle of)."""
    root = tmp_path_factory.mktemp("inputs")
    for folder in ("good", "crash", "big"):
        (root / folder).mkdir()
    npz.export(synth.generate("humanoid", faces=30000, frames=8).animation(), root / "big" / "big.npz")
    for k, shape in enumerate(("snake", "hand", "humanoid", "quadruped")):
        npz.export(synth.generate(shape, faces=1200, frames=3, seed=k).animation(),
                   root / "good" / f"{shape}.npz")
    shutil.copy(root / "good" / "snake.npz", root / "crash" / f"{CRASH}.npz")
    return root


@pytest.fixture(scope="module")
def sequential(inputs, tmp_path_factory):
    """The skeletons of the good inputs, extracted in this process."""
    out = tmp_path_factory.mktemp("sequential")
    assert main(["batch", str(inputs / "good"), "-o", str(out), "-q", "--jobs", "1"]) == 0
    return skeleton_docs(out)


def _child_env(**extra) -> dict:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([SRC, os.environ.get("PYTHONPATH", "")]),
           "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1", **extra}
    return env


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """The address of a `dask scheduler` with two `dask worker` processes (one thread each), started as
    a user would, whose workers kill themselves on the input named CRASH."""
    folder = tmp_path_factory.mktemp("cluster")
    file = folder / "scheduler.json"
    env = _child_env(**{TEST_KILL_VARIABLE: CRASH})
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env, "cwd": folder}
    processes = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
                                   "--port", "0", "--no-dashboard", "--scheduler-file", str(file)], **quiet)]
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written whole before the scheduler listens, not atomically
        address = json.loads(file.read_text())["address"]
        processes += [subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                                        "--host", "127.0.0.1", "--no-dashboard"], **quiet) for _ in range(2)]
        with distributed.Client(address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)
            yield address, client
            client.shutdown()  # the scheduler closes its workers: quicker than signals
    finally:  # the workers first, while the scheduler is there to see them leave
        for group in (processes[1:], processes[:1]):
            for process in group:
                process.terminate()
            for process in group:
                try:
                    process.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    process.kill()


def assert_no_half_result(out: Path) -> None:
    """Each input done has every file; no other result folder, no scratch folder of a killed writer."""
    rows = read_rows(out)
    assert not [p.name for p in out.rglob(".*")]
    for name, row in rows.items():
        assert row["status"] in ("done", "failed", "skipped", "not run")
        if row["status"] in ("done", "skipped"):
            assert all((out / name / file).stat().st_size > 0 for file in FILES)
        else:
            assert not (out / name).exists()


def test_local_cluster_gives_the_sequential_skeletons_and_a_crashing_input_fails(
        inputs, sequential, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(TEST_KILL_VARIABLE, CRASH)  # the workers the batch spawns inherit it
    out = tmp_path / "out"
    code = main(["batch", str(inputs / "crash"), str(inputs / "good"), "-o", str(out), "--jobs", "2",
                 "--retries", "1"])
    captured = capsys.readouterr()
    assert code == 1
    assert "a local Dask cluster of 2 worker processes" in captured.out
    has_bokeh = importlib.util.find_spec("bokeh") is not None
    assert ("dashboard http://127.0.0.1:" in captured.out) == has_bokeh
    errors = captured.err.strip().splitlines()
    assert len(errors) == 1 and f"{CRASH}.npz" in errors[0] and WORKER_DIED in errors[0]
    rows = read_rows(out)
    assert rows[CRASH]["status"] == "failed" and "on each of 2 tries" in rows[CRASH]["error"]
    assert skeleton_docs(out) == sequential
    assert_no_half_result(out)
    assert json.loads((out / "batch.json").read_text())["workers"] == 2


def test_dask_scheduler_and_workers_give_the_sequential_skeletons_and_a_rerun_skips(
        inputs, sequential, scheduler, tmp_path, capsys):
    address, _ = scheduler
    out = tmp_path / "out"
    assert main(["batch", str(inputs / "good"), "-o", str(out), "--scheduler", address]) == 0
    assert f"the Dask cluster at {address} (2 workers now)" in capsys.readouterr().out
    assert skeleton_docs(out) == sequential
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("skeleton.json")}
    assert main(["batch", str(inputs / "good"), "-o", str(out), "--scheduler", address]) == 0
    assert "0 done, 4 skipped, 0 failed" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in out.rglob("skeleton.json")} == stamps


def test_an_input_that_kills_every_worker_is_one_failed_row(inputs, scheduler, tmp_path, capsys):
    address, _ = scheduler
    out = tmp_path / "out"
    assert main(["batch", str(inputs / "crash"), str(inputs / "good" / "snake.npz"), "-o", str(out), "-q",
                 "--scheduler", address]) == 1
    rows = read_rows(out)
    assert rows["snake"]["status"] == "done" and rows[CRASH]["status"] == "failed"
    assert WORKER_DIED in rows[CRASH]["error"] and "2 tries" in rows[CRASH]["error"]
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert_no_half_result(out)


def test_a_worker_killed_mid_task(inputs, scheduler, tmp_path):
    """SIGKILL the worker of the first task seen running (big.npz, submitted first): that task alone is
    run again elsewhere (the scheduler counts it suspicious once), and the batch ends with every input
    done."""
    address, client = scheduler
    out = tmp_path / "out"

    def suspicious():
        return client.run_on_scheduler(lambda dask_scheduler: sum(
            prefix.suspicious for name, prefix in dask_scheduler.task_prefixes.items() if name == "run_one"))

    before = suspicious()
    batch = subprocess.Popen([sys.executable, "-m", "kinskel", "batch", str(inputs / "big"), str(inputs / "good"),
                              "-o", str(out), "-q", "--scheduler", address], env=_child_env(),
                             stderr=subprocess.PIPE, text=True)
    killed, seen, deadline = None, {}, time.monotonic() + 60
    while killed is None and batch.poll() is None and time.monotonic() < deadline:
        for worker, keys in client.processing().items():
            for key in keys:
                seen.setdefault((worker, key), time.monotonic())
                if killed is None and time.monotonic() - seen[(worker, key)] > 0.1:
                    killed = worker
                    os.kill(client.run(os.getpid, workers=[worker])[worker], signal.SIGKILL)
        time.sleep(0.02)
    _, err = batch.communicate(timeout=120)
    assert killed is not None, "no task ran long enough to be killed"
    assert batch.returncode == 0, err
    assert suspicious() == before + 1
    rows = read_rows(out)
    assert sorted(rows) == ["big", "hand", "humanoid", "quadruped", "snake"]
    assert {row["status"] for row in rows.values()} == {"done"}
    assert_no_half_result(out)
    client.wait_for_workers(2, timeout=60)  # the nanny restarts the killed one


def test_ctrl_c_cancels_the_tasks_and_writes_not_run_rows(inputs, scheduler, tmp_path):
    address, client = scheduler
    many = tmp_path / "many"
    many.mkdir()
    for k in range(8):
        shutil.copy(inputs / "good" / "hand.npz", many / f"hand{k}.npz")
    out = tmp_path / "out"
    batch = subprocess.Popen([sys.executable, "-m", "kinskel", "batch", str(many), "-o", str(out), "-q",
                              "--scheduler", address], env=_child_env(), stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    deadline = time.monotonic() + 60
    while not list(out.glob("*/skeleton.json")) and batch.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(batch.pid, signal.SIGINT)  # as a terminal's Ctrl-C: to the batch's process group
    _, err = batch.communicate(timeout=60)
    assert batch.returncode == 130 and "interrupted" in err and "Traceback" not in err
    statuses = [row["status"] for row in read_rows(out).values()]
    # a result written but not yet reported to the batch is 'not run' (a rerun skips it)
    assert len(statuses) == 8 and set(statuses) <= {"done", "not run"} and "not run" in statuses
    deadline = time.monotonic() + 10
    while any(client.processing().values()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(client.processing().values()), "the batch left tasks on the cluster"


def test_an_unreachable_scheduler_is_one_line_and_exit_2(inputs, tmp_path, capsys):
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    start = time.monotonic()
    assert main(["batch", str(inputs / "good"), "-o", str(tmp_path / "out"), "--scheduler",
                 f"tcp://127.0.0.1:{port}", "--connect-timeout", "1"]) == 2
    assert time.monotonic() - start < 10
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--scheduler tcp://127.0.0.1:{port}: cannot reach" in err[0]
    assert not (tmp_path / "out" / "batch.csv").exists()


HIDE_DASK = """
import sys
class HideDask:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("dask", "distributed"):
            raise ImportError(f"No module named {name!r} (hidden by the test)")
sys.meta_path.insert(0, HideDask())
from kinskel.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_without_dask_the_batch_runs_in_process_and_says_so(inputs, sequential, tmp_path):
    out = tmp_path / "out"
    two = [str(inputs / "good" / f"{name}.npz") for name in ("snake", "hand")]
    run = [sys.executable, "-c", HIDE_DASK, "batch", *two, "-o", str(out), "--jobs", "2"]
    proc = subprocess.run(run, capture_output=True, text=True, env=_child_env())
    assert proc.returncode == 0, proc.stderr
    assert "Dask is not installed (pip install 'kinskel[dask]'): the inputs run in this process" in proc.stdout
    assert skeleton_docs(out) == {name: sequential[name] for name in ("snake", "hand")}
    run[run.index(str(out))] = str(tmp_path / "again")
    proc = subprocess.run([*run[:-2], "--scheduler", "tcp://127.0.0.1:1"], capture_output=True, text=True,
                          env=_child_env())
    assert proc.returncode == 2 and "Dask is not installed" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
