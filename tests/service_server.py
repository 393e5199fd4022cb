"""Start and read a real ``rotri-exec serve`` on a free 127.0.0.1 port (shared by the service tests)."""

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_health(url, proc=None, log=None, timeout=180):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if proc is not None and proc.poll() is not None:
            log.seek(0)
            raise RuntimeError("server died: " + log.read().decode(errors="replace"))
        try:
            if httpx.get(url + "/v1/health", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise RuntimeError("server did not start")


def start_cli_server(*args):
    """(process, url, port, log file) of ``rotri-exec serve --port <free> *args``, healthy."""
    port = free_port()
    log = tempfile.TemporaryFile()  # noqa: SIM115 - the server writes to it; not a pipe: a full pipe would block the server
    proc = subprocess.Popen([sys.executable, "-m", "rotri_exec.cli", "serve", "--port", str(port), *args],
                            cwd=ROOT, env=dict(os.environ, PYTHONUNBUFFERED="1"), stdout=log,
                            stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_health(url, proc, log)
    except Exception:
        proc.kill()
        raise
    return proc, url, port, log


def children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def alive(pid: int) -> bool:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z"


def workers_of(pid: int) -> list[int]:
    """The planning processes of a server process (its spawned children but the resource tracker)."""
    out = []
    for p in children(pid):
        try:
            cmd = Path(f"/proc/{p}/cmdline").read_bytes()
        except OSError:
            continue
        if alive(p) and b"multiprocessing" in cmd and b"resource_tracker" not in cmd:
            out.append(p)
    return out


def rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0
