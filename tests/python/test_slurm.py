"""Refits as batch jobs on a real single-node Slurm (Debian's slurm-wlm and munge, started here
on loopback): three journalled scans refitted as three array tasks, each result the bytes of a
local `gonio fit`; a task killed midway leaves the previous fit until a new one is whole."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest

from conftest import GONIOD, SOURCE, Goniod, spec, free_port
from gonio_client import Client

GONIO = os.environ.get("GONIO_BINARY", str(Path(GONIOD).with_name("gonio")))
SCRIPT = SOURCE / "config" / "batch" / "refit-array.sbatch"
NEEDED = ["munged", "slurmctld", "slurmd", "sbatch", "squeue", "scancel", "sinfo"]


def memory_mb() -> int:
    with open("/proc/meminfo") as f:
        return int(f.readline().split()[1]) // 1024


def which(name: str) -> str | None:
    return shutil.which(name) or next((p for p in (f"/usr/sbin/{name}", f"/usr/bin/{name}") if os.access(p, os.X_OK)),
                                      None)


class Slurm:
    """munged, slurmctld and slurmd in a folder of their own, on loopback ports of their own."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.env = dict(os.environ, SLURM_CONF=str(root / "slurm.conf"))
        host = socket.gethostname()
        for d in ("spool", "state", "munge"):
            (root / d).mkdir()
        key = root / "munge" / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o400)
        self.munge_socket = root / "munge" / "munge.socket"
        (root / "slurm.conf").write_text(f"""ClusterName=gonio-test
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={free_port()}
SlurmdPort={free_port()}
AuthType=auth/munge
AuthInfo=socket={self.munge_socket}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmUser=root
SlurmdUser=root
SlurmctldPidFile={root}/slurmctld.pid
SlurmdPidFile={root}/slurmd.pid
SlurmdSpoolDir={root}/spool
StateSaveLocation={root}/state
SlurmctldLogFile={root}/slurmctld.log
SlurmdLogFile={root}/slurmd.log
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
KillWait=2
NodeName={host} NodeAddr=127.0.0.1 CPUs={os.cpu_count()} RealMemory={memory_mb()} State=UNKNOWN
PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP
""")
        self.procs: list[subprocess.Popen] = []

    def start(self) -> str | None:
        """None once the node takes jobs; else why it cannot."""
        m = self.root / "munge"
        self.procs.append(subprocess.Popen(
            [which("munged"), "-F", f"--key-file={m / 'munge.key'}", f"--socket={self.munge_socket}",
             f"--pid-file={m / 'munged.pid'}", f"--log-file={m / 'munged.log'}", f"--seed-file={m / 'seed'}", "-f"],
            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT))
        conf = self.env["SLURM_CONF"]
        for daemon in ("slurmctld", "slurmd"):
            self.procs.append(subprocess.Popen([which(daemon), "-D", "-f", conf], env=self.env,
                                               stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            dead = [p for p in self.procs if p.poll() is not None]
            if dead:
                return f"{dead[0].args[0]} exited {dead[0].returncode} (logs in {self.root})"
            r = subprocess.run(["sinfo", "-h", "-o", "%t"], env=self.env, capture_output=True, text=True)
            if r.returncode == 0 and r.stdout.strip() in ("idle", "mix", "alloc"):
                return None
            time.sleep(0.2)  # the daemons announce nothing: their state is asked for
        return f"the node never became idle (logs in {self.root})"

    def stop(self) -> None:
        for p in reversed(self.procs):
            p.terminate()
        for p in self.procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()

    def sbatch(self, *args: str, options: str) -> subprocess.CompletedProcess:
        env = dict(self.env, GONIO=GONIO, GONIO_FIT_OPTIONS=options)
        # The script asks 8 GiB a task, as a 1024 atlas needs; these small fits take far less.
        return subprocess.run(["sbatch", "--parsable", "--mem=1G", *args], env=env, capture_output=True, text=True)

    def state(self, job: str) -> str:
        r = subprocess.run(["squeue", "-h", "-j", job, "-o", "%T"], env=self.env, capture_output=True, text=True)
        return r.stdout.strip()


@pytest.fixture
def slurm():
    missing = [n for n in NEEDED if not which(n)]
    if missing:
        pytest.skip(f"no {', '.join(missing)}: the batch test needs Debian's slurm-wlm and munge (.ci/install-deps)")
    if os.geteuid() != 0:
        pytest.skip("slurmd runs jobs as their users only when started as root: run the batch test as root")
    with tempfile.TemporaryDirectory(prefix="gonio-slurm-") as d:
        s = Slurm(Path(d))
        try:
            why = s.start()
            if why:
                pytest.skip(f"Slurm does not start on this machine: {why}")
            yield s
        finally:
            s.stop()


def journalled_scans(root: Path, n: int) -> list[Path]:
    """n scans of 3 views each, run by goniod --sim, left as their state directory holds them."""
    root.mkdir(parents=True, exist_ok=True)
    g = Goniod(root)
    g.start()
    try:
        c = Client(socket=g.socket)
        ids = [c.create_scan(spec(3, seed=k + 1))["id"] for k in range(n)]
        events = c.events()
        next(events)  # connected before the starts: no end is missed
        for i in ids:
            c.start(i)
        ended = set()
        for e in events:
            if e.type == "scan" and e.data["id"] in ids and e.data["state"] in ("completed", "failed", "aborted"):
                assert e.data["state"] == "completed", e.data
                ended.add(e.data["id"])
                if ended == set(ids):
                    break
    finally:
        g.stop()
    return [g.state / "scans" / i for i in ids]


def local_fit(scan: Path, root: Path, *options: str) -> bytes:
    """report.json of `gonio fit` of a copy of `scan` (its views and spec, no fit), run here."""
    copy = root / scan.name
    shutil.copytree(scan, copy, ignore=shutil.ignore_patterns("fit"))
    subprocess.run([GONIO, "fit", str(copy), *options], check=True, capture_output=True)
    return (copy / "fit" / options[1] / "report.json").read_bytes()


def wait_done(s: Slurm, job: str, timeout: float = 300) -> None:
    deadline = time.monotonic() + timeout
    while s.state(job):
        assert time.monotonic() < deadline, f"job {job} still {s.state(job)}"
        time.sleep(0.2)


def test_three_scans_refit_as_an_array_each_as_a_local_fit_and_a_killed_task_keeps_the_last(slurm):
    with tempfile.TemporaryDirectory(prefix="gonio-refit-") as d:
        root = Path(d)
        scans = journalled_scans(root / "goniod", 3)
        listing = root / "scans.txt"
        listing.write_text("".join(f"{s}\n" for s in scans))

        r = slurm.sbatch("--wait", "--array=0-2%2", f"--output={root}/task-%a.out", str(SCRIPT), str(listing),
                         options="--atlas 64")
        assert r.returncode == 0, r.stderr + "".join(p.read_text() for p in root.glob("task-*.out"))
        for k, scan in enumerate(scans):
            out = (root / f"task-{k}.out").read_text()
            assert f"gonio-refit: fitted {scan}" in out, out
            local = local_fit(scan, root / f"local-{k}", "--atlas", "64")
            assert (scan / "fit" / "64" / "report.json").read_bytes() == local, f"task {k} differs from a local fit"

        # The same again: nothing to do, and the tasks succeed saying so.
        r = slurm.sbatch("--wait", "--array=0-2", f"--output={root}/again-%a.out", str(SCRIPT), str(listing),
                         options="--atlas 64")
        assert r.returncode == 0, r.stderr
        assert "is current, nothing to do" in (root / "again-1.out").read_text()

        # Other options, a task killed while it writes its results (its first staged file seen):
        # the previous fit stays whole. At 1024 texels a side that is a second into the task.
        subprocess.run([GONIO, "fit", str(scans[0]), "--atlas", "1024"], check=True, capture_output=True)
        fit_dir = scans[0] / "fit" / "1024"
        before = {p.name: p.read_bytes() for p in fit_dir.iterdir() if ".tmp." not in p.name}
        r = slurm.sbatch("--array=0", f"--output={root}/killed-%a.out", str(SCRIPT), str(listing),
                         options="--atlas 1024 --max-clusters 1")
        assert r.returncode == 0, r.stderr
        job = r.stdout.strip().split(";")[0]
        deadline = time.monotonic() + 120
        while not list(fit_dir.glob("*.tmp.*")):
            assert time.monotonic() < deadline, f"job {job} wrote no staged file: {slurm.state(job)!r}"
            assert "gonio-refit:" not in ((root / "killed-0.out").read_text() if (root / "killed-0.out").exists()
                                          else ""), "the task ended before any staged file was seen"
            time.sleep(0.005)  # nothing announces the file: looked for
        subprocess.run(["scancel", "--signal=KILL", "--full", job], env=slurm.env, check=True)
        wait_done(slurm, job)
        assert "gonio-refit: fitted" not in (root / "killed-0.out").read_text(), "the task ended before its kill"
        assert list(fit_dir.glob("*.tmp.*")), "killed while writing, it left its staged files"
        after = {p.name: p.read_bytes() for p in fit_dir.iterdir() if ".tmp." not in p.name}
        assert "fitted-from.json" not in after, "a fit cut short must not pass for current"
        before.pop("fitted-from.json")
        assert after == before, "a killed task changed the previous fit"
        r = slurm.sbatch("--wait", "--array=0", f"--output={root}/resubmitted-%a.out", str(SCRIPT), str(listing),
                         options="--atlas 1024 --max-clusters 1")
        assert r.returncode == 0, r.stderr
        assert "gonio-refit: fitted" in (root / "resubmitted-0.out").read_text()
        new = (fit_dir / "report.json").read_bytes()
        assert new == local_fit(scans[0], root / "local-again", "--atlas", "1024", "--max-clusters", "1")
        assert not list(fit_dir.glob("*.tmp.*")), "the killed task's staged files stayed"


def test_the_indexed_job_manifest_runs_one_fit_per_index():
    yaml = pytest.importorskip("yaml")
    job = yaml.safe_load((SOURCE / "config" / "batch" / "refit-indexed-job.yaml").read_text())
    assert job["kind"] == "Job" and job["spec"]["completionMode"] == "Indexed"
    container = job["spec"]["template"]["spec"]["containers"][0]
    script = container["args"][0]
    assert "JOB_COMPLETION_INDEX" in script and 'gonio fit "$scan" $GONIO_FIT_OPTIONS' in script
    assert {e["name"] for e in container["env"]} == {"GONIO_FIT_OPTIONS"}
    # The pod's script as bash runs it, with gonio as a stand-in that records its arguments.
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        (d / "gonio").write_text('#!/bin/sh\necho "$@" > "$RECORD"\nexit 3\n')
        (d / "gonio").chmod(0o755)
        (d / "scans.txt").write_text("/var/lib/gonio/scans/scan-0001\n/var/lib/gonio/scans/scan-0002\n")
        env = dict(os.environ, PATH=f"{d}:{os.environ['PATH']}", JOB_COMPLETION_INDEX="1", GONIO_FIT_OPTIONS="--atlas 1024",
                   RECORD=str(d / "args"))
        r = subprocess.run(["bash", "-c", script.replace("/etc/gonio-refit/scans.txt", str(d / "scans.txt"))],
                           env=env, capture_output=True, text=True)
        assert r.returncode == 0 and "is current, nothing to do" in r.stdout, r.stdout + r.stderr
        assert (d / "args").read_text().split() == ["fit", "/var/lib/gonio/scans/scan-0002", "--atlas", "1024"]
