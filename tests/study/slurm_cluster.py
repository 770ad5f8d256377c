"""A real single-node Slurm for the tests: munged, MariaDB, slurmdbd, slurmctld and slurmd as plain daemons.

Debian packages: slurm-wlm (slurmctld, slurmd, client tools), slurmdbd, munge, mariadb-server. Everything
lives in one temporary folder (configs, state, logs, sockets); ports are picked free; SLURM_CONF points
the client tools (sbatch, sacct, scontrol, used by submitit) at this cluster. What is known to matter:
proctrack/linuxproc and task/none (no cgroups, no systemd), select/cons_tres, the host's real short
hostname with its CPU count, munge's socket folder mode 755, and cred_expire=10 so a requeued job runs
again after ~10 s instead of 120 s. Accounting is real (slurmdbd on MariaDB) because submitit reads job
states with sacct.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

DAEMONS = ("munged", "mariadbd", "slurmdbd", "slurmctld", "slurmd")


def available() -> str | None:
    """None if every daemon and tool is installed, else the reason the Slurm tests skip."""
    missing = [d for d in (*DAEMONS, "mariadb-install-db", "sbatch", "sacct", "scontrol", "sacctmgr")
               if shutil.which(d) is None and not Path(f"/usr/sbin/{d}").exists()]
    if missing:
        return ("no Slurm test cluster: missing " + ", ".join(missing)
                + " (apt-get install slurm-wlm slurmdbd munge mariadb-server)")
    if os.geteuid() != 0:
        return "the Slurm test cluster runs its daemons as root (SlurmUser=root)"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _which(name: str) -> str:
    return shutil.which(name) or f"/usr/sbin/{name}"


class SlurmCluster:
    def __init__(self, root: Path, cpus: int = 2):
        self.root = root
        self.cpus = cpus
        self.host = socket.gethostname().split(".")[0]
        self.procs: dict[str, subprocess.Popen] = {}
        self.pidfiles: dict[str, Path] = {}
        self.conf = root / "slurm.conf"
        self.env = {**os.environ, "SLURM_CONF": str(self.conf)}

    # -- lifecycle -------------------------------------------------------------------------------------
    def start(self) -> SlurmCluster:
        r = self.root
        for d in ("munge", "state", "spool", "log", "db"):
            (r / d).mkdir(parents=True, exist_ok=True)
        os.chmod(r, 0o755)
        os.chmod(r / "munge", 0o755)  # munged refuses a socket folder others can write to
        key = r / "munge" / "munge.key"
        key.write_bytes(os.urandom(1024))
        os.chmod(key, 0o400)
        self.munge_socket = r / "munge" / "munge.sock"
        self._daemon("munged", [_which("munged"), "--foreground", "--force", f"--key-file={key}",
                                f"--socket={self.munge_socket}", f"--pid-file={r / 'munge' / 'munged.pid'}",
                                f"--log-file={r / 'log' / 'munged.log'}", f"--seed-file={r / 'munge' / 'seed'}"])
        self._wait(lambda: self.munge_socket.exists(), "munged")
        self._mariadb()
        ports = {k: _free_port() for k in ("dbd", "ctld", "slurmd")}
        self._write_configs(ports)
        self._daemon("slurmdbd", [_which("slurmdbd"), "-D"])  # reads slurmdbd.conf beside $SLURM_CONF
        self._wait(lambda: self._port_open(ports["dbd"]), "slurmdbd")
        self._daemon("slurmctld", [_which("slurmctld"), "-D", "-i", "-f", str(self.conf)])
        self._wait(lambda: self._run("scontrol", "ping").returncode == 0, "slurmctld")
        self._daemon("slurmd", [_which("slurmd"), "-D", "-f", str(self.conf), "-N", self.host])
        self._wait(lambda: "idle" in self._run("sinfo", "-h", "-o", "%T").stdout, "slurmd (node idle)", timeout=60)
        self._wait(lambda: self._run("sacct", "-n", "-X", "-o", "JobID").returncode == 0, "accounting (sacct)")
        return self

    def stop(self) -> None:
        if "slurmctld" in self.procs and self.procs["slurmctld"].poll() is None:
            self._run("scancel", "--full", "--partition=debug")  # this cluster's jobs only (SLURM_CONF)
        for name in reversed(list(self.procs)):
            proc = self.procs[name]
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for name in reversed(list(self.procs)):
            proc = self.procs[name]
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        # Job steps (slurmstepd, srun, the job's python) outlive slurmd: end those of this cluster, found
        # by the SLURM_CONF in their environment, each by its pid.
        mark = f"SLURM_CONF={self.conf}".encode()
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit() or int(entry.name) == os.getpid():
                continue
            try:
                if mark in (entry / "environ").read_bytes().split(b"\0"):
                    os.kill(int(entry.name), signal.SIGKILL)
            except (OSError, ProcessLookupError):
                pass

    # -- helpers ---------------------------------------------------------------------------------------
    def _daemon(self, name: str, argv: list[str]) -> None:
        log = open(self.root / "log" / f"{name}.out", "w")  # noqa: SIM115 (kept open for the daemon's life)
        self.procs[name] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=self.env,
                                            start_new_session=True)

    def _wait(self, ready, what: str, timeout: float = 30) -> None:
        deadline = time.time() + timeout
        while time.time() < deadline:
            for name, proc in self.procs.items():
                if proc.poll() is not None:
                    raise RuntimeError(f"{name} exited ({proc.returncode}) while waiting for {what}:\n"
                                       + self.log(name))
            if ready():
                return
            time.sleep(0.2)
        raise RuntimeError(f"{what} not ready after {timeout} s:\n" + "\n".join(self.log(n) for n in self.procs))

    def log(self, name: str) -> str:
        parts = []
        for f in (self.root / "log").glob(f"{name}*"):
            parts.append(f"--- {f.name}\n" + f.read_text()[-3000:])
        return "\n".join(parts)

    def _run(self, *argv: str) -> subprocess.CompletedProcess:
        return subprocess.run(list(argv), capture_output=True, text=True, env=self.env, timeout=30)

    def run(self, *argv: str) -> str:
        out = self._run(*argv)
        if out.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)}: {out.stderr}")
        return out.stdout

    @staticmethod
    def _port_open(port: int) -> bool:
        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", port)) == 0

    def _mariadb(self) -> None:
        r = self.root
        subprocess.run([_which("mariadb-install-db"), "--no-defaults", f"--datadir={r / 'db'}", "--user=root",
                        "--auth-root-authentication-method=normal", "--skip-test-db"],
                       check=True, capture_output=True)
        self.mysql_socket = r / "mysql.sock"
        self.mysql_port = _free_port()
        self._daemon("mariadbd", [_which("mariadbd"), "--no-defaults", f"--datadir={r / 'db'}",
                                  f"--socket={self.mysql_socket}", f"--port={self.mysql_port}",
                                  "--bind-address=127.0.0.1", "--user=root", f"--pid-file={r / 'mysql.pid'}",
                                  f"--log-error={r / 'log' / 'mariadb.err'}", "--innodb-buffer-pool-size=32M",
                                  "--skip-name-resolve"])
        self._wait(lambda: self.mysql_socket.exists(), "mariadbd")

    def _write_configs(self, ports: dict[str, int]) -> None:
        r = self.root
        auth = f"AuthInfo=socket={self.munge_socket}"
        dbd = r / "slurmdbd.conf"
        dbd.write_text(f"""\
AuthType=auth/munge
{auth}
DbdHost=localhost
DbdAddr=127.0.0.1
DbdPort={ports['dbd']}
SlurmUser=root
LogFile={r / 'log' / 'slurmdbd.log'}
PidFile={r / 'slurmdbd.pid'}
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort={self.mysql_port}
StorageUser=root
StorageLoc=slurm_acct_db
""")
        os.chmod(dbd, 0o600)
        self.conf.write_text(f"""\
ClusterName=augstudy-test
SlurmctldHost={self.host}(127.0.0.1)
SlurmctldPort={ports['ctld']}
SlurmdPort={ports['slurmd']}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation={r / 'state'}
SlurmdSpoolDir={r / 'spool'}
SlurmctldPidFile={r / 'slurmctld.pid'}
SlurmdPidFile={r / 'slurmd.pid'}
SlurmctldLogFile={r / 'log' / 'slurmctld.log'}
SlurmdLogFile={r / 'log' / 'slurmd.log'}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SchedulerParameters=sched_interval=1
AuthInfo=socket={self.munge_socket},cred_expire=10
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=127.0.0.1
AccountingStoragePort={ports['dbd']}
AccountingStoragePass={self.munge_socket}
JobAcctGatherType=jobacct_gather/none
JobRequeue=1
MaxArraySize=1001
MinJobAge=300
KillWait=5
InactiveLimit=0
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName={self.host} NodeAddr=127.0.0.1 CPUs={self.cpus} State=UNKNOWN
PartitionName=debug Nodes={self.host} Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
""")
