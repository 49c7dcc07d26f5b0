"""A Ray head node on this machine, on loopback: for the Ray executor's test and benchmark,
or to try ``a3d study --executor ray`` on one computer.

It runs ``ray start --head --block`` from this interpreter's environment (so its workers
import this installation of a3d) in a session of its own, every port picked free, and is
stopped by signalling that one process, which takes its Ray processes down with it.
Never ``ray stop``: that stops every Ray cluster on the machine.

Ray from 2.52 on authenticates with a token (``RAY_AUTH_TOKEN``); the head gets the
caller's, or a fresh random one, and this process's environment carries it while the
head runs so that ``ray.init`` here connects (and stays on loopback, see LOOPBACK_ENV).
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from a3d.errors import ConfigError
from hil.scenario.processes import free_port, wait_until

READY_LINE = "Ray runtime started"
PORT_OPTIONS = (
    "--node-manager-port",
    "--object-manager-port",
    "--ray-client-server-port",
    "--dashboard-agent-listen-port",
    "--dashboard-agent-grpc-port",
    "--runtime-env-agent-port",
    "--metrics-export-port",
)
OBJECT_STORE_BYTES = 100_000_000  # results are a few kB of JSON: the minimum will do
# Ray turns 127.0.0.1 into the machine's network address unless it is told that this is
# no multi-machine cluster (its switch for macOS and Windows): then it stays on loopback.
LOOPBACK_VAR = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
LOOPBACK_ENV = {LOOPBACK_VAR: "0"}


@contextmanager
def local_ray_head(cpus: int = 2, timeout_s: float = 120.0) -> Iterator[str]:
    """Start a head node with ``cpus`` CPUs; yields its address ``127.0.0.1:PORT``."""
    if "ray" in sys.modules and os.environ.get(LOOPBACK_VAR) != "0":
        raise ConfigError(
            f"local_ray_head must start before this process imports ray (Ray reads "
            f"{LOOPBACK_VAR} when it is imported)"
        )
    ray_bin = Path(sys.executable).with_name("ray")
    if not ray_bin.exists():
        raise ConfigError(f"no {ray_bin}: install the ray extra (pip install -e '.[ray]')")
    # Short: Ray's unix sockets live under it, and a socket path has ~107 characters.
    temp = Path(tempfile.mkdtemp(prefix="a3d-ray-", dir="/tmp"))
    port = free_port()
    ports = [x for opt in PORT_OPTIONS for x in (opt, str(free_port()))]
    token = os.environ.get("RAY_AUTH_TOKEN") or secrets.token_hex(16)
    env = {**os.environ, **LOOPBACK_ENV, "RAY_AUTH_TOKEN": token}
    log_path = temp / "head.log"
    cmd = [str(ray_bin), "start", "--head", "--block", "--port", str(port),
           "--node-ip-address", "127.0.0.1", "--num-cpus", str(cpus), "--temp-dir", str(temp),
           "--include-dashboard=false", "--disable-usage-stats",
           "--object-store-memory", str(OBJECT_STORE_BYTES), *ports]  # fmt: skip
    saved = {k: os.environ.get(k) for k in ("RAY_AUTH_TOKEN", *LOOPBACK_ENV)}
    with log_path.open("w") as log:
        proc = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )
    try:

        def ready() -> bool:
            if proc.poll() is not None:
                raise ConfigError(f"the Ray head exited: {log_path.read_text()[-2000:]}")
            return READY_LINE in log_path.read_text()

        wait_until(ready, timeout_s, "the Ray head node", poll_s=0.2)
        os.environ.update({**LOOPBACK_ENV, "RAY_AUTH_TOKEN": token})
        yield f"127.0.0.1:{port}"
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(60.0)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        shutil.rmtree(temp, ignore_errors=True)
