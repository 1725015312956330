"""Scale-out for real: `crushgen sweep --slurm` on a private single-node SLURM, and `--scheduler` against
a Dask scheduler and worker started as separate processes.

The SLURM test starts its own controller and node daemon (Debian's ``slurm-wlm`` with ``munge``; root
only) with a configuration, state and ports of its own under a temporary directory, so it never
touches a SLURM the machine may already run.  Where that is impossible it skips and says why.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from crushgen.store import RESULTS

pytestmark = pytest.mark.lammps

TINY = ["--sizes", "6-9", "--grains", "4", "--set", "packing.spheres=50", "--profile", "qiu2023-basalt-quick"]
#: the console script of the environment the tests run in
CRUSHGEN = [str(Path(sys.executable).parent / "crushgen")]
DAEMONS = ("slurmctld", "slurmd", "munged", "sbatch", "squeue", "scancel", "scontrol")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def slurm_conf(root: Path) -> str:
    host = socket.gethostname()
    return "\n".join([
        "ClusterName=crushgentest", f"SlurmctldHost={host}", "SlurmUser=root", "SlurmdUser=root",
        "AuthType=auth/munge", "CredType=cred/munge",
        f"StateSaveLocation={root}/state", f"SlurmdSpoolDir={root}/spool",
        f"SlurmctldPidFile={root}/slurmctld.pid", f"SlurmdPidFile={root}/slurmd.pid",
        f"SlurmctldPort={free_port()}", f"SlurmdPort={free_port()}",
        "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none", "MpiDefault=none",
        "SelectType=select/cons_tres", "SelectTypeParameters=CR_Core", "SchedulerType=sched/backfill",
        "ReturnToService=2", "JobAcctGatherType=jobacct_gather/none", "AccountingStorageType=accounting_storage/none",
        f"SlurmctldLogFile={root}/slurmctld.log", f"SlurmdLogFile={root}/slurmd.log",
        f"NodeName={host} CPUs={os.cpu_count() or 1} RealMemory=2000 State=UNKNOWN",
        f"PartitionName=crushgen Nodes={host} Default=YES MaxTime=INFINITE State=UP", "",
    ])


def _why_no_slurm() -> str | None:
    if os.name != "posix" or os.geteuid() != 0:
        return "a private SLURM needs root (slurmd runs jobs as their user)"
    missing = [d for d in DAEMONS if shutil.which(d) is None]
    if missing:
        return f"SLURM is not installed ({', '.join(missing)} missing): apt-get install slurm-wlm munge"
    try:
        import dask_jobqueue  # noqa: F401
    except ImportError:
        return "dask-jobqueue is not installed: pip install 'crushgen[slurm]'"
    return None


def _munge_running() -> bool:
    probe = subprocess.run("munge -n | unmunge", shell=True, capture_output=True, text=True)
    return probe.returncode == 0


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    """The environment of a running private SLURM (its SLURM_CONF), torn down afterwards."""
    reason = _why_no_slurm()
    if reason:
        pytest.skip(reason)
    root = tmp_path_factory.mktemp("slurm")
    (root / "state").mkdir()
    (root / "spool").mkdir()
    conf = root / "slurm.conf"
    conf.write_text(slurm_conf(root))
    env = {**os.environ, "SLURM_CONF": str(conf)}
    started_munge = False
    if not _munge_running():
        Path("/run/munge").mkdir(parents=True, exist_ok=True)
        subprocess.run(["munged", "--force"], capture_output=True)
        started_munge = True
        if not _munge_running():
            pytest.skip("munged would not start (is /etc/munge/munge.key there?)")
    for daemon in ("slurmctld", "slurmd"):
        done = subprocess.run([daemon, "-f", str(conf)], env=env, capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"{daemon} would not start: {(done.stderr or done.stdout).strip()[-400:]}")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        state = subprocess.run(["sinfo", "-h", "-o", "%T"], env=env, capture_output=True, text=True).stdout.strip()
        if state.startswith("idle"):
            break
        time.sleep(0.5)
    else:
        pytest.skip(f"the private SLURM node never became idle (state {state!r}); see {root}/slurmd.log")
    yield env
    subprocess.run(["scancel", "--user", "root"], env=env, capture_output=True)
    subprocess.run(["scontrol", "shutdown"], env=env, capture_output=True)
    if started_munge:
        subprocess.run(["pkill", "-x", "munged"], capture_output=True)


def _rows(out: Path) -> pd.DataFrame:
    path = out / RESULTS
    return pd.read_parquet(path) if path.exists() else pd.DataFrame(columns=["digest", "run_dir"])


def _result_times(out: Path) -> dict[str, float]:
    return {p.parent.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*/result.json")}


def test_a_sweep_on_slurm_survives_a_killed_job_and_resumes_losing_nothing(slurm, tmp_path):
    out = tmp_path / "sweep"
    strays = set(Path.cwd().glob("slurm-*.out"))
    cmd = [*CRUSHGEN, "sweep", "--slurm", "--jobs", "1", "--cores", "1", "--memory", "1GB",
           "--walltime", "00:15:00", *TINY, "--out", str(out)]
    first = subprocess.Popen(cmd, env=slurm, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while len(_rows(out)) < 1:
            assert first.poll() is None or len(_rows(out)), first.stdout.read()
            assert time.monotonic() < deadline, "no crush finished on SLURM within 5 minutes"
            time.sleep(0.5)
        # the allocation ends under the campaign: its worker job is cancelled, then the sweep is interrupted
        jobs = subprocess.run(["squeue", "-h", "-o", "%i"], env=slurm, capture_output=True, text=True).stdout.split()
        subprocess.run(["scancel", *jobs], env=slurm, check=True)
        os.killpg(first.pid, signal.SIGINT)
        first.wait(timeout=60)
    finally:
        if first.poll() is None:
            os.killpg(first.pid, signal.SIGKILL)
    kept = _rows(out)
    assert 1 <= len(kept) <= 4 and kept["complete"].all()
    before = _result_times(out)
    again = subprocess.run(cmd, env=slurm, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout[-2000:] + again.stderr[-2000:]
    final = _rows(out)
    assert len(final) == 4 and final["digest"].is_unique and final["sigma"].gt(0).all()
    # nothing already finished was crushed again: its result files are untouched
    after = _result_times(out)
    assert {name: after[name] for name in before} == before
    assert set(kept["digest"]) <= set(final["digest"])
    # the crushes ran in SLURM jobs: the controller allocated one for each of the two sweeps
    log = (Path(slurm["SLURM_CONF"]).parent / "slurmctld.log").read_text()
    assert log.count("sched: Allocate JobId=") >= 2, log[-2000:]
    # the jobs' output files are kept in the sweep, not dropped where the sweep was started
    assert list((out / "slurm-logs").glob("*.out")) and set(Path.cwd().glob("slurm-*.out")) == strays


@contextlib.contextmanager
def separate_dask_cluster():
    """The address of a `dask scheduler` and one single-threaded `dask worker`, each a process of its
    own on 127.0.0.1, stopped on exit."""
    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
    if dask is None:
        pytest.skip("the dask command line is not installed")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", "127.0.0.1:0"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        procs.append(subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                                       "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        yield address
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)


def test_a_sweep_runs_on_a_scheduler_and_worker_started_separately(tmp_path):
    """`--scheduler` against `dask scheduler` and `dask worker` processes of their own, on 127.0.0.1."""
    with separate_dask_cluster() as address:
        out = tmp_path / "sweep"
        done = subprocess.run([*CRUSHGEN, "sweep", "--scheduler", address, *TINY, "--out", str(out)],
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
        table = _rows(out)
        assert len(table) == 4 and table["complete"].all() and table["digest"].is_unique
        # a resume through the same scheduler finds every crush done and redoes none
        before = _result_times(out)
        again = subprocess.run([*CRUSHGEN, "sweep", "--scheduler", address, *TINY, "--out", str(out)],
                               capture_output=True, text=True, timeout=300)
        assert again.returncode == 0 and len(before) == 4 and _result_times(out) == before


def test_a_calibration_runs_its_candidates_on_a_separate_scheduler(tmp_path):
    """`crushgen calibrate --scheduler`: every candidate campaign goes to that cluster; one that does
    not answer is an engine error before anything is crushed."""
    cal = [*CRUSHGEN, "calibrate", "--classes", "9-12", "--grains", "3", "--max-evals", "2", "--no-predict",
           "--profile", "qiu2023-basalt-quick", "--set", "packing.spheres=50"]
    lost = tmp_path / "lost"
    refused = subprocess.run([*cal, "--scheduler", f"tcp://127.0.0.1:{free_port()}", "--out", str(lost),
                              "--save", str(lost / "p.toml")], capture_output=True, text=True, timeout=300)
    assert refused.returncode == 3 and "scheduler" in refused.stderr + refused.stdout, refused.stderr[-2000:]
    assert not list(lost.glob("campaigns/*/runs/*/result.json"))
    with separate_dask_cluster() as address:
        out = tmp_path / "cal"
        done = subprocess.run([*cal, "--scheduler", address, "--out", str(out), "--save", str(out / "p.toml")],
                              capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
        tables = [_rows(d) for d in (out / "campaigns").iterdir()]
        assert tables and all(len(t) == 3 and t["complete"].all() for t in tables)
        assert "strength_scale" in (out / "p.toml").read_text()
