"""Tests for sweeps/ (store.py, executors.py, runner.py).

The sweeps run a small real MuJoCo simulation, :func:`box_rollout`: a box, sized like the tool,
is pushed along a floor (``box-push``) or lifted (``box-lift``) by a motor whose force is drawn
from the seed. Whether it moves depends on its mass, friction and that force, through contact
physics; nothing here mocks the store or the runner. The kill/resume test runs a sweep in a
real subprocess and SIGKILLs it halfway.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import os
import pickle
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import mujoco
import numpy as np
import pytest

from toolanalogy_envs.assembly import Assembly, Box, Part
from toolanalogy_envs.errors import ToolAnalogyError, UnknownNameError
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.errors import (
    ExecutorError,
    JobFailedError,
    MissingDependencyError,
    ReasonerError,
    StoreError,
    SweepError,
)
from toolanalogy_reasoner.sweeps import (
    Job,
    JobSpec,
    LocalProcessExecutor,
    RayExecutor,
    ResultRow,
    ResultStore,
    SerialExecutor,
    WorkerContext,
    default_code_version,
    executor_for,
    grid,
    result_key,
    run_sweep,
    summarize,
    task_code_version,
)

CODE_VERSION = "test-box-rollout-1"
EXEC_LOG_ENV = "TOOLANALOGY_TEST_EXEC_LOG"  # file each rollout appends a line to when it ends
DELAY_ENV = "TOOLANALOGY_TEST_DELAY"  # "S" or "S@N": sleep S [s] per rollout (of seeds >= N)
REPO = Path(__file__).resolve().parents[1]

_BOX_XML = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <geom type="plane" size="1 1 0.1" friction="{mu} 0.005 0.0001"/>
    <body pos="0 0 {hz}">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <geom type="box" size="{hx} {hy} {hz}" mass="{mass}" friction="{mu} 0.005 0.0001"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="{joint}" gear="{force}" ctrlrange="0 1" ctrllimited="true"/>
  </actuator>
</mujoco>
"""
_NOMINAL_FORCE = {"box-push": 8.0, "box-lift": 12.0}  # [N], scaled by U(0.8, 1.2) per seed
_MOVE = 0.05  # [m] displacement after 1 s that counts as success


def box_rollout(task: str, tool: Tool, *, seed: int, mass: float | None = None) -> dict:
    """Push or lift a box the size of ``tool`` for 1 s of simulated time.

    The motor force [N] is ``nominal * U(0.8, 1.2)`` drawn from ``seed``. Success means the box
    moved more than 5 cm along the motor's axis: against Coulomb friction ``mu m g`` when
    pushing, against gravity ``m g`` when lifting.
    """
    if task == "explode":
        raise ValueError("task 'explode' always raises (used to test failure reporting)")
    if task == "crash":
        os._exit(3)  # a worker dying in native code
    rng = np.random.default_rng(seed)
    force = _NOMINAL_FORCE[task] * rng.uniform(0.8, 1.2)
    hx, hy, hz = np.asarray(tool.extent) / 2
    mass = tool.mass if mass is None else mass
    xml = _BOX_XML.format(
        mu=tool.friction,
        hx=hx,
        hy=hy,
        hz=hz,
        mass=mass,
        force=force,
        joint="x" if task == "box-push" else "z",
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.ctrl[:] = 1.0
    mujoco.mj_step(model, data, nstep=int(round(1.0 / model.opt.timestep)))
    moved = float(data.qpos[0] if task == "box-push" else data.qpos[1])
    unstable = not np.all(np.isfinite(data.qpos))
    if os.environ.get(DELAY_ENV):  # pacing for the kill tests; changes no result
        delay, _, min_seed = os.environ[DELAY_ENV].partition("@")
        if seed >= int(min_seed or 0):
            time.sleep(float(delay))
    if os.environ.get(EXEC_LOG_ENV):
        line = json.dumps([task, tool.content_hash, mass, seed, os.getpid()]) + "\n"
        fd = os.open(os.environ[EXEC_LOG_ENV], os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        try:
            os.write(fd, line.encode())  # one short O_APPEND write: atomic across processes
        finally:
            os.close(fd)
    return {
        "success": bool(moved > _MOVE and not unstable),
        "unstable": unstable,
        "sim_time": float(data.time),
        "metrics": {"moved": moved, "force": force},
    }


def mass_edit_rollout(task: str, tool: Tool, *, seed: int, mass: float | None = None) -> dict:
    """:func:`box_rollout` on ``tool.with_mass(mass)``: the mass edit the real rollout makes."""
    return box_rollout(task, tool if mass is None else tool.with_mass(mass), seed=seed)


def box_tool(name: str, size=(0.10, 0.08, 0.06), mass: float = 0.5, friction: float = 1.0) -> Tool:
    """A one-part box tool with exact box collision (no convex decomposition needed)."""
    assembly = Assembly(
        [Part("body", Box(tuple(size)), None)],
        {"grasp": ("body", (0.5, 0.0, 1.0)), "contact": ("body", (1.0, 0.0, 0.0))},
    )
    return Tool.from_assembly(assembly, mass=mass, name=name, friction=friction)


def sweep_jobs(n_seeds: int = 4) -> list[Job]:
    """Two tools x two tasks x two masses x seeds; masses near the thresholds, so mixed results."""
    tools = [box_tool("slippery", friction=0.6), box_tool("grippy", size=(0.2, 0.1, 0.05))]
    return grid(["box-push", "box-lift"], tools, masses=[None, 1.1], seeds=range(n_seeds))


def exec_log(path: Path) -> Counter:
    """How often each (task, tool hash, mass, seed) was executed, from the execution log."""
    if not path.exists():
        return Counter()
    return Counter(tuple(json.loads(line)[:4]) for line in path.read_text().splitlines())


def sweep(jobs, store, executor, **kwargs):
    """``run_sweep`` with the box rollout, the test code version and no progress bar."""
    kwargs = {"rollout_fn": box_rollout, "code_version": CODE_VERSION, "progress": False} | kwargs
    return run_sweep(jobs, store, executor, **kwargs)


def job_id(job: Job) -> tuple:
    return (job.task, job.tool.content_hash, job.resolved_mass, job.seed)


def outcomes(rows) -> list[tuple]:
    return [r.outcome() for r in rows]


@pytest.fixture
def exec_log_path(tmp_path, monkeypatch) -> Path:
    path = tmp_path / "executions.log"
    monkeypatch.setenv(EXEC_LOG_ENV, str(path))
    return path


@pytest.fixture(scope="module")
def reference_rows(tmp_path_factory) -> list[ResultRow]:
    """The table of :func:`sweep_jobs`, computed in-process once."""
    store = tmp_path_factory.mktemp("ref") / "ref.sqlite"
    result = sweep(sweep_jobs(), store, SerialExecutor())
    return list(result.rows)


# -- the test rollout itself ---------------------------------------------------------------------
def test_box_rollout_outcome_comes_from_physics_and_is_deterministic():
    light, heavy = box_tool("light", mass=0.3), box_tool("heavy", mass=3.0)
    assert box_rollout("box-push", light, seed=0)["success"]
    assert not box_rollout("box-push", heavy, seed=0)["success"]
    assert box_rollout("box-lift", light, seed=0)["success"]
    assert not box_rollout("box-lift", heavy, seed=0)["success"]
    # Lower friction lets the same force push a heavier box.
    assert box_rollout("box-push", box_tool("ice", mass=1.2, friction=0.3), seed=0)["success"]
    assert box_rollout("box-push", light, seed=5) == box_rollout("box-push", light, seed=5)


def test_reference_table_is_mixed_so_comparisons_can_fail(reference_rows):
    successes = [r.success for r in reference_rows]
    assert len(reference_rows) == len(sweep_jobs()) == 32
    assert 0 < sum(successes) < len(successes)


# -- jobs and keys -------------------------------------------------------------------------------
def test_key_changes_with_every_field_and_none_mass_means_the_tools_own():
    tool = box_tool("a")
    base = Job("box-push", tool, None, 3).key(CODE_VERSION)
    assert base == Job("box-push", tool, 0.5, 3).key(CODE_VERSION)
    assert base == Job("box-push", tool, np.float32(0.5), 3).key(CODE_VERSION)
    assert base == Job("box-push", tool.with_name("renamed"), None, 3).key(CODE_VERSION)
    others = {
        Job("box-lift", tool, None, 3).key(CODE_VERSION),
        Job("box-push", box_tool("a", friction=0.7), None, 3).key(CODE_VERSION),
        Job("box-push", tool, 0.6, 3).key(CODE_VERSION),
        Job("box-push", tool, None, 4).key(CODE_VERSION),
        Job("box-push", tool, None, 3).key(CODE_VERSION + "-next"),
    }
    assert base not in others and len(others) == 5
    assert base == result_key("box-push", tool.content_hash, 0.5, 3, CODE_VERSION)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"task": ""}, "task must be a non-empty string"),
        ({"seed": -1}, "seed must be an int >= 0"),
        ({"seed": True}, "seed must be an int >= 0"),
        ({"seed": 1.5}, "seed must be an int >= 0"),
        ({"mass": -0.1}, "mass must be finite and > 0"),
        ({"mass": float("nan")}, "mass must be finite and > 0"),
        ({"mass": "1kg"}, "mass must be a number"),
        ({"tool": object()}, "must be a toolanalogy_envs.Tool"),
    ],
)
def test_bad_jobs_are_refused_with_a_clear_error(kwargs, message):
    args = {"task": "box-push", "tool": box_tool("a"), "mass": None, "seed": 0} | kwargs
    with pytest.raises(SweepError, match=message):
        Job(**args)


def test_default_code_version_names_the_envs_version_and_a_custom_rollout():
    import toolanalogy_envs

    version = default_code_version()
    assert version == f"toolanalogy_envs={toolanalogy_envs.__version__};rollout_schema=1"
    assert default_code_version(toolanalogy_envs.rollout) == version
    custom = default_code_version(box_rollout)
    assert custom == f"{version};rollout_fn={box_rollout.__module__}.box_rollout"


def test_the_default_rollout_refuses_an_unknown_task_before_running_anything(tmp_path):
    with pytest.raises(UnknownNameError, match="valid tasks are: pull, scoop, reach"):
        run_sweep([Job("fly", box_tool("a"))], tmp_path / "s.sqlite", SerialExecutor())
    with ResultStore(tmp_path / "s.sqlite") as store:
        assert len(store) == 0


def test_errors_share_the_project_root():
    for err in (SweepError, StoreError, ExecutorError, JobFailedError, MissingDependencyError):
        assert issubclass(err, ReasonerError) and issubclass(err, ToolAnalogyError)


def test_tools_survive_pickling_with_the_same_hash():
    tool = box_tool("a")
    clone = pickle.loads(pickle.dumps(tool))
    assert clone.content_hash == tool.content_hash
    assert box_rollout("box-push", clone, seed=1) == box_rollout("box-push", tool, seed=1)


# -- the store -----------------------------------------------------------------------------------
def _row(key: str, **changes) -> ResultRow:
    metrics = {"moved": np.float64(0.2), "path": np.arange(3)}  # numpy values get converted
    row = ResultRow(key=key, task="t", tool_name="a", tool_hash="h", mass=1.0, seed=0,
                    code_version="v", success=True, unstable=False, sim_time=1.0,
                    wall_time=0.1, metrics=metrics)  # fmt: skip
    return dataclasses.replace(row, **changes)


def test_store_is_wal_and_keeps_the_first_result_of_a_key(tmp_path):
    path = tmp_path / "s.sqlite"
    with ResultStore(path) as store:
        assert store.put(_row("k1"))
        assert not store.put(_row("k1", success=False))
        assert store.put_many([_row("k2", seed=1), _row("k3", seed=2)]) == 2
        assert len(store) == 3 and "k2" in store and "nope" not in store
        assert store.get("k1").success is True
        assert store.get("k1").metrics == {"moved": 0.2, "path": [0, 1, 2]}
        assert store.done_keys(["k1", "k3", "k9"]) == {"k1", "k3"}
        store.put(_row("k4", task="u", code_version="w"))
        assert [r.key for r in store.rows(task="u")] == ["k4"]
        assert [r.key for r in store.rows(["k1", "k4"], task="t")] == ["k1"]
        assert [r.key for r in store.rows(code_version="v")] == ["k1", "k2", "k3"]
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    conn.close()
    with ResultStore(path, readonly=True) as reader:
        assert [r.key for r in reader.rows()] == ["k1", "k2", "k3", "k4"]
        with pytest.raises(StoreError, match="read-only"):
            reader.put(_row("k4"))


def test_store_refuses_bad_metrics_and_foreign_files(tmp_path):
    with ResultStore(tmp_path / "s.sqlite") as store:
        with pytest.raises(StoreError, match="not JSON-serialisable"):
            store.put(_row("k", metrics={"tool": object()}))
        assert len(store) == 0
    (tmp_path / "junk.sqlite").write_bytes(b"this is not a database" * 100)
    with pytest.raises(StoreError, match="cannot open result store"):
        ResultStore(tmp_path / "junk.sqlite")
    with pytest.raises(StoreError, match="does not exist"):
        ResultStore(tmp_path / "missing.sqlite", readonly=True)


def test_a_reader_sees_each_row_as_soon_as_it_is_committed(tmp_path):
    path = tmp_path / "s.sqlite"
    with ResultStore(path) as writer, ResultStore(path, readonly=True) as reader:
        for i in range(5):
            writer.put(_row(f"k{i}", seed=i))
            assert len(reader) == i + 1


# -- the runner ----------------------------------------------------------------------------------
def test_process_pool_gives_the_serial_table_and_a_rerun_runs_nothing(
    tmp_path, exec_log_path, reference_rows
):
    jobs = sweep_jobs()
    store = tmp_path / "pool.sqlite"
    with LocalProcessExecutor(n_workers=2) as pool:
        first = sweep(jobs, store, pool)
    assert (first.n_run, first.n_skipped) == (32, 0)
    assert outcomes(first.rows) == outcomes(reference_rows)
    assert len({r.key for r in first.rows}) == 32
    assert set(exec_log(exec_log_path).values()) == {1}

    again = sweep(jobs + jobs[:3], store, SerialExecutor())
    assert (again.n_run, again.n_skipped) == (0, 32)
    assert outcomes(again.rows) == outcomes(reference_rows)
    assert sum(exec_log(exec_log_path).values()) == 32


def _run_direct(executor, fn, tools, masses) -> set[int]:
    """Run ``fn`` on ``tools`` x ``masses`` (seed 0) through ``executor.run``, check every
    outcome against a direct call, and return the pids of the processes that ran them."""
    context = WorkerContext(fn, {t.content_hash: t for t in tools})
    specs = [JobSpec(f"{t.name}-{m}", "box-push", t.content_hash, m, 0) for t in tools
             for m in masses]
    got = {o.key: o for o in executor.run(context, specs)}
    expected = {f"{t.name}-{m}": fn("box-push", t, seed=0, mass=m) for t in tools for m in masses}
    assert {k: (o.error, o.success, o.metrics) for k, o in got.items()} == \
        {k: (None, e["success"], e["metrics"]) for k, e in expected.items()}
    return {int(o.worker.rsplit(":", 1)[1]) for o in got.values()}


def _two_sweeps(executor) -> set[int]:
    """Two sweeps with different tools and rollout functions; the pids that ran them."""
    first = _run_direct(executor, box_rollout,
                        [box_tool("a"), box_tool("b", size=(0.2, 0.1, 0.05))], [None])
    second = _run_direct(executor, mass_edit_rollout, [box_tool("c", mass=0.9)], [None, 1.4, 2.0])
    return first | second


@pytest.mark.skipif(sys.platform == "win32", reason="reads /proc")
def test_one_pool_serves_every_sweep_until_close_and_each_sweep_gets_its_own_context():
    """A training run makes about twenty sweeps: the workers are kept between them, each
    sweep's jobs run with that sweep's tools and rollout function, and close() stops them."""
    pool = LocalProcessExecutor(n_workers=2)
    workers = _two_sweeps(pool)
    assert len(workers) <= 2, "a sweep started new worker processes"
    assert workers <= _children(os.getpid())
    pool.close()
    assert _wait_gone(workers), "close() left the workers running"
    # A sweep after close() starts a new pool.
    assert _run_direct(pool, box_rollout, [box_tool("d")], [None]).isdisjoint(workers)
    pool.close()


def test_summary_counts_successes_per_tool_and_mass(reference_rows):
    summary = summarize(reference_rows)
    assert len(summary) == 2 * 2 * 2  # task x tool x mass
    assert [(s.task, s.tool_name, s.mass) for s in summary] == sorted(
        (s.task, s.tool_name, s.mass) for s in summary
    )
    for s in summary:
        rows = [
            r
            for r in reference_rows
            if (r.task, r.tool_hash, r.mass) == (s.task, s.tool_hash, s.mass)
        ]
        assert s.n == len(rows) == 4
        assert s.success_rate == sum(r.success for r in rows) / 4


def test_tools_reach_workers_whole_and_can_change_mass_there(tmp_path):
    # Tool validation caches an rtree on the mesh; a plainly pickled rtree comes back empty.
    jobs = [Job("box-lift", box_tool("a"), mass, 0) for mass in (None, 0.8, 1.4)]
    with LocalProcessExecutor(n_workers=1) as pool:
        result = sweep(jobs, tmp_path / "s.sqlite", pool, rollout_fn=mass_edit_rollout)
    expected = [box_rollout("box-lift", box_tool("a", mass=m), seed=0) for m in (0.5, 0.8, 1.4)]
    assert [r.metrics for r in result.rows] == [e["metrics"] for e in expected]
    assert [r.success for r in result.rows] == [True, True, False]


def test_a_failing_rollout_is_reported_not_stored_and_retried_on_rerun(tmp_path):
    tool = box_tool("a")
    jobs = [
        Job("box-push", tool, None, 0),
        Job("explode", tool, None, 0),
        Job("box-push", tool, None, 1),
    ]
    store = tmp_path / "s.sqlite"
    with pytest.raises(JobFailedError, match="1 of 3 rollouts failed") as info:
        sweep(jobs, store, SerialExecutor())
    assert "always raises" in str(info.value)
    assert [f.job.task for f in info.value.failures] == ["explode"]
    result = sweep(jobs, store, SerialExecutor(), on_error="skip")
    assert (result.n_run, result.n_skipped, len(result.failures)) == (0, 2, 1)
    assert len(result.rows) == 2


def test_a_worker_that_dies_is_replaced_and_only_its_own_job_fails(
    tmp_path, exec_log_path, monkeypatch
):
    monkeypatch.setenv(DELAY_ENV, "0.1")  # keeps other jobs in flight when the crash comes
    tool = box_tool("a")
    jobs = [Job("box-push", tool, None, s) for s in range(6)]
    jobs.insert(2, Job("crash", tool, None, 0))
    with pytest.raises(JobFailedError, match="1 of 7 rollouts failed") as info:
        sweep(jobs, tmp_path / "s.sqlite", LocalProcessExecutor(n_workers=2))
    assert "worker process died while running this job on its own" in str(info.value)
    assert [f.job.task for f in info.value.failures] == ["crash"]
    with ResultStore(tmp_path / "s.sqlite") as store:
        assert sorted(r.seed for r in store.rows()) == list(range(6))
    # Only the job running beside the crash may run again (the pool stops every worker).
    assert sum(exec_log(exec_log_path).values()) <= 6 + 1


class _SubmitAfterCrashExecutor(LocalProcessExecutor):
    """Holds each submit after a crash job until that job has broken the pool.

    This forces the race seen in CI: a worker dies between one wait and the next submit.
    """

    def _new_pool(self):
        pool = super()._new_pool()
        real_submit, crashes = pool.submit, []

        def submit(fn, ticket, spec):
            cf.wait(crashes)
            future = real_submit(fn, ticket, spec)
            if spec.task == "crash":
                crashes.append(future)
            return future

        pool.submit = submit
        return pool


def test_a_worker_death_between_submissions_is_survived(tmp_path):
    tool = box_tool("a")
    jobs = [Job("box-push", tool, None, s) for s in range(5)]
    jobs.insert(1, Job("crash", tool, None, 0))
    with pytest.raises(JobFailedError, match="1 of 6 rollouts failed") as info:
        sweep(jobs, tmp_path / "s.sqlite", _SubmitAfterCrashExecutor(n_workers=2))
    assert [f.job.task for f in info.value.failures] == ["crash"]
    with ResultStore(tmp_path / "s.sqlite") as store:
        assert sorted(r.seed for r in store.rows()) == list(range(5))


def test_an_unpicklable_rollout_fn_gives_a_clear_error(tmp_path):
    with pytest.raises(ExecutorError, match="must be a module-level function"):
        sweep(
            sweep_jobs(1),
            tmp_path / "s.sqlite",
            LocalProcessExecutor(n_workers=1),
            rollout_fn=lambda task, tool, *, seed, mass: {},
        )


def test_executor_arguments_are_checked():
    with pytest.raises(ExecutorError, match="n_workers"):
        LocalProcessExecutor(n_workers=0)
    with pytest.raises(ExecutorError, match="'fork' is unsafe"):
        LocalProcessExecutor(start_method="fork")
    with pytest.raises(SweepError, match="on_error"):
        sweep([], "unused.sqlite", SerialExecutor(), on_error="ignore")


# -- kill and resume -----------------------------------------------------------------------------
_CHILD = textwrap.dedent(
    """
    import signal, sys
    # Ctrl-C as a terminal delivers it: a shell without job control starts background jobs
    # (CI's) with SIGINT ignored, and Python then leaves it ignored.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from test_sweeps import sweep, sweep_jobs
    from toolanalogy_reasoner.sweeps import LocalProcessExecutor
    jobs = sweep_jobs(int(sys.argv[2]))[int(sys.argv[3]):int(sys.argv[4])]
    executor = LocalProcessExecutor(n_workers=int(sys.argv[5]))
    sweep(jobs, sys.argv[1], executor)
    """
)


def _start_child(store: Path, n_seeds: int, start: int, stop: int, workers: int, **env):
    """Run a slice of :func:`sweep_jobs` as a sweep in a fresh Python process."""
    path = os.pathsep.join(
        [str(Path(__file__).parent), str(REPO), os.environ.get("PYTHONPATH", "")]
    )
    return subprocess.Popen(
        [
            sys.executable,
            "-c",
            _CHILD,
            str(store),
            str(n_seeds),
            str(start),
            str(stop),
            str(workers),
        ],
        env=os.environ | {"PYTHONPATH": path} | env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _count_rows(path: Path) -> int:
    if not path.exists():
        return 0
    try:
        with ResultStore(path, readonly=True) as store:
            return len(store)
    except (StoreError, sqlite3.Error):  # the child is still creating the file
        return 0


def _children(pid: int) -> set[int]:
    """Pids of the live direct children of ``pid`` (its workers), read from /proc."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        if int(fields[1]) == pid and fields[0] not in ("Z", "X"):
            found.add(int(stat.parent.name))
    return found


def _wait_gone(pids: set[int], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not all(_is_gone(pid) for pid in pids):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def _is_gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")  # a zombie has exited; only its parent's reaping is left


def _signal_after_rows(child: subprocess.Popen, store: Path, n_rows: int, sig: int):
    """Send ``sig`` to a sweep once ``n_rows`` are stored; return its stderr and its workers."""
    try:
        deadline = time.monotonic() + 120
        while _count_rows(store) < n_rows:
            assert child.poll() is None, f"sweep ended before the signal: {child.communicate()}"
            assert time.monotonic() < deadline, f"the sweep stored < {n_rows} rows in 120 s"
            time.sleep(0.05)
        workers = _children(child.pid)
        child.send_signal(sig)
        _, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == -sig
    return err, workers


@pytest.mark.skipif(sys.platform == "win32", reason="uses SIGKILL and /proc")
def test_sigkill_halfway_then_rerun_gives_the_same_table_and_reruns_no_stored_job(
    tmp_path, exec_log_path, reference_rows
):
    store, jobs, n_workers = tmp_path / "s.sqlite", sweep_jobs(), 2
    child = _start_child(store, 4, 0, len(jobs), n_workers, **{DELAY_ENV: "0.15"})
    _, workers = _signal_after_rows(child, store, 8, signal.SIGKILL)
    assert len(workers) >= n_workers
    assert _wait_gone(workers), "workers outlived the killed sweep"

    with ResultStore(store, readonly=True) as reader:
        assert reader.integrity_check() == "ok"
        stored_at_kill = {(r.task, r.tool_hash, r.mass, r.seed) for r in reader.rows()}
    assert 8 <= len(stored_at_kill) < len(jobs), "the kill did not land halfway"

    resumed = sweep(jobs, store, LocalProcessExecutor(n_workers))
    assert resumed.n_skipped == len(stored_at_kill)
    assert resumed.n_run == len(jobs) - len(stored_at_kill)
    assert outcomes(resumed.rows) == outcomes(reference_rows)

    runs = exec_log(exec_log_path)
    assert set(runs) == {job_id(j) for j in jobs}
    assert all(runs[k] == 1 for k in stored_at_kill), "a stored job ran again"
    # Only jobs that had not been stored at the kill ran twice: per worker, one it had
    # finished whose result was not yet committed, and one it was running.
    assert sum(runs.values()) - len(jobs) <= 2 * n_workers


@pytest.mark.skipif(sys.platform == "win32", reason="uses SIGINT and /proc")
def test_ctrl_c_stops_running_rollouts_at_once_and_keeps_stored_rows(tmp_path, exec_log_path):
    store = tmp_path / "s.sqlite"
    # Seeds 0 and 1 are quick; from seed 2 on each rollout takes 30 s, so once 2 rows are
    # stored both workers are inside long rollouts when Ctrl-C comes.
    child = _start_child(store, 4, 0, 4, 2, **{DELAY_ENV: "30@2"})
    err, workers = _signal_after_rows(child, store, 2, signal.SIGINT)
    assert "KeyboardInterrupt" in err
    assert _wait_gone(workers, timeout=5), "Ctrl-C left workers running"
    # The sweep stopped its running rollouts rather than wait 30 s for them.
    assert len(exec_log_path.read_text().splitlines()) == _count_rows(store) == 2


def test_two_sweeps_writing_one_store_at_once_do_not_corrupt_it(tmp_path, reference_rows):
    store, n = tmp_path / "s.sqlite", len(sweep_jobs())
    pace = {DELAY_ENV: "0.05"}  # long enough for the two writers to overlap
    children = [_start_child(store, 4, 0, 20, 1, **pace), _start_child(store, 4, 12, n, 1, **pace)]
    seen = []
    while any(c.poll() is None for c in children):
        seen.append(_count_rows(store))  # a reader working alongside both writers
        time.sleep(0.05)
    for child in children:
        out, err = child.communicate()
        assert child.returncode == 0, err
    assert seen == sorted(seen)
    with ResultStore(store, readonly=True) as reader:
        assert reader.integrity_check() == "ok"
        assert outcomes(reader.rows()) == outcomes(reference_rows)


# -- Ray -----------------------------------------------------------------------------------------
def test_executor_for_names_what_is_wrong_with_an_executor_choice():
    with pytest.raises(SweepError, match="unknown executor 'dask'"):
        executor_for(None, executor="dask")
    with pytest.raises(SweepError, match="needs the Ray executor"):
        executor_for(2, ray_address="auto")
    with pytest.raises(SweepError, match="Ray cannot"):
        executor_for(0, executor="ray")
    assert isinstance(executor_for(0), SerialExecutor)


def test_ray_executor_without_ray_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail
    with pytest.raises(MissingDependencyError, match=r"pip install toolanalogy\[distributed\]"):
        RayExecutor()


@pytest.mark.distributed
def test_ray_executor_gives_the_process_pool_table(tmp_path):
    ray = pytest.importorskip(
        "ray", reason="Ray is not installed (pip install toolanalogy[distributed])"
    )
    pool = sweep(sweep_jobs(), tmp_path / "pool.sqlite", LocalProcessExecutor(n_workers=2))
    path = os.pathsep.join([str(Path(__file__).parent), str(REPO)])
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"PYTHONPATH": path}},
    )
    try:
        executor = RayExecutor(n_workers=2)
        assert executor.n_workers == 2
        result = sweep(sweep_jobs(), tmp_path / "ray.sqlite", executor)
        # The actors are kept between sweeps, and load each sweep's own context.
        assert len(_two_sweeps(executor)) <= 2, "a sweep started new actors"
        tool = box_tool("a")
        with pytest.raises(JobFailedError, match="Ray actor died") as info:
            sweep([Job("box-push", tool), Job("crash", tool)], tmp_path / "crash.sqlite", executor)
        assert [f.job.task for f in info.value.failures] == ["crash"]
        executor.close()
        assert ray.is_initialized(), "an executor must not shut down a Ray it did not start"
    finally:
        ray.shutdown()
    assert result.n_run == len(pool.rows) == 32
    assert outcomes(result.rows) == outcomes(pool.rows)


# -- the real rollout ----------------------------------------------------------------------------
def _ready_task() -> tuple[str, str] | None:
    """A task (``pull``) whose env is registered and whose source tool exists, or None."""
    import toolanalogy_envs as envs

    for task, env_id in envs.TASK_ENV_IDS.items():
        sources = envs.tool_names(task=task, role="source")
        if env_id in envs.ALL_ENV_IDS and sources:
            return task, sources[0]
    return None


def test_a_sweep_of_the_real_rollout_is_stored_resumed_and_matches_a_direct_call(tmp_path):
    import toolanalogy_envs as envs

    ready = _ready_task()
    if ready is None:
        pytest.skip(f"no task has both a registered env and a source tool yet: {envs.ALL_ENV_IDS}")
    task, tool = ready
    jobs = grid([task], [tool], seeds=range(2))
    store = tmp_path / "real.sqlite"
    first = run_sweep(jobs, store, LocalProcessExecutor(n_workers=2), progress=False)
    assert first.n_run == 2 and first.code_version == task_code_version(task)
    assert {r.task for r in first.rows} == {envs.TASK_ENV_IDS[task]}
    assert all(r.sim_time > 0 and r.wall_time > 0 for r in first.rows)
    again = run_sweep(jobs, store, SerialExecutor(), progress=False)
    assert again.n_run == 0 and outcomes(again.rows) == outcomes(first.rows)
    direct = envs.rollout(task, tool, seed=0)
    assert (first.rows[0].success, first.rows[0].unstable) == (direct.success, direct.unstable)
    assert first.rows[0].metrics == json.loads(json.dumps(direct.metrics))


def test_the_store_key_tracks_only_the_tasks_simulator_sources():
    pull, reach = task_code_version("pull"), task_code_version("reach")
    assert "pull_src=" in pull and "reach_src=" in reach and pull != reach
    assert pull == task_code_version("ToolPull-v0")
    with pytest.raises(UnknownNameError, match="pull"):
        task_code_version("pul")


def test_the_code_fingerprint_ignores_layout_and_docs_but_not_code(tmp_path):
    from toolanalogy_reasoner.sweeps.code_version import _code_fingerprint

    def fingerprint(text):
        path = tmp_path / "m.py"
        path.write_text(text)
        return _code_fingerprint(path)

    base = fingerprint('"""Doc."""\ndef f(x):\n    """Doc."""\n    return x + 1\n')
    assert fingerprint("def f(x):  # a comment\n\n    return (x +\n            1)\n") == base
    assert fingerprint("def f(x):\n    return x + 2\n") != base


def test_executor_for_reads_a_workers_count_like_every_command():
    from toolanalogy_reasoner.sweeps import executor_for

    assert isinstance(executor_for(0), SerialExecutor)
    pool = executor_for(2)
    assert isinstance(pool, LocalProcessExecutor) and pool.n_workers == 2
    for bad in (-1, True, 1.5):
        with pytest.raises(SweepError, match="workers must be an int >= 0"):
            executor_for(bad)
