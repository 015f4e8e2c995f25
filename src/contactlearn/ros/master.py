"""A private ROS master: ``roscore`` on a free local port, stopped with everything it started
(and nothing else) — for the tests, the benchmarks and ``contactlearn sim --ros --roscore``."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
import xmlrpc.client
from dataclasses import dataclass
from pathlib import Path

from ..errors import ContactLearnError


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class RosMaster:
    """A running ``roscore`` of ours: its URI and process (the leader of its own process group,
    so that stopping it stops the rosmaster and rosout it spawned, and only those)."""

    uri: str
    process: subprocess.Popen
    log_dir: Path

    @property
    def env(self) -> dict[str, str]:
        """The environment for processes that should use this master (local, no DNS)."""
        return {
            **os.environ,
            "ROS_MASTER_URI": self.uri,
            "ROS_IP": "127.0.0.1",
            "ROS_LOG_DIR": str(self.log_dir),
        }

    def stop(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()

    def __enter__(self) -> RosMaster:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def start_master(log_dir: str | Path, *, timeout: float = 20.0) -> RosMaster:
    """Start ``roscore -p PORT`` on a free port; return once the master answers.

    Parameters
    ----------
    log_dir : folder for ROS's logs (``ROS_LOG_DIR``); created
    timeout : [s] how long to wait for the master
    """
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    port = free_port()
    uri = f"http://127.0.0.1:{port}/"
    env = {**os.environ, "ROS_MASTER_URI": uri, "ROS_IP": "127.0.0.1", "ROS_LOG_DIR": str(log_dir)}
    try:
        process = subprocess.Popen(
            ["roscore", "-p", str(port)],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=(log_dir / "roscore.out").open("wb"),
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    except FileNotFoundError:
        msg = "roscore not found: install ROS 1 (apt-get install ros-core)"
        raise ContactLearnError(msg) from None
    master = RosMaster(uri, process, log_dir)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            msg = f"roscore on port {port} exited with {process.returncode} (see {log_dir / 'roscore.out'})"
            raise ContactLearnError(msg)
        try:
            code, _, _ = xmlrpc.client.ServerProxy(uri).getPid("/contactlearn")
            if code == 1 and _has_rosout(uri):
                return master
        except OSError:
            pass
        time.sleep(0.1)
    master.stop()
    msg = f"roscore on port {port} did not answer within {timeout:.0f} s"
    raise ContactLearnError(msg)


def _has_rosout(uri: str) -> bool:
    """Whether /rosout is up (nodes log through it; its absence slows their start)."""
    code, _, state = xmlrpc.client.ServerProxy(uri).getSystemState("/contactlearn")
    return code == 1 and any(topic == "/rosout" for topic, _ in state[1])
