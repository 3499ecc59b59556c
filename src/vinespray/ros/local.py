"""A private ROS 1 system on this machine: a ``rosmaster`` on 127.0.0.1 at a free port and the
processes started against it (the nodes, tools), each stopped by its own process id.

For tests, benchmarks and trying the nodes out without touching another ROS system: ROS_HOME
and the logs go into ``work_dir``. Plain Python (subprocess and XML-RPC), no rospy needed.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path
from types import TracebackType
from typing import Any


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LocalRos:
    """A rosmaster on a free port (``/use_sim_time`` set to ``sim_time``) and its processes.

    ``python_path`` is put in front of ``PYTHONPATH`` for the processes (e.g. a source tree).
    Use as a context manager: leaving it stops every process it started.
    """

    def __init__(
        self, work_dir: str | Path, *, sim_time: bool, python_path: str | None = None
    ) -> None:
        self.work_dir = Path(work_dir)
        self.work_dir.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        home = self.work_dir / "ros_home"
        home.mkdir(exist_ok=True)
        paths = (python_path, os.environ.get("PYTHONPATH"))
        self.env = {
            **os.environ,
            "ROS_MASTER_URI": self.uri,
            "ROS_IP": "127.0.0.1",
            "ROS_HOME": str(home),
            "ROS_LOG_DIR": str(home / "log"),
            "PYTHONPATH": os.pathsep.join(p for p in paths if p),
        }
        self.env.pop("ROS_HOSTNAME", None)
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.master: Any = xmlrpc.client.ServerProxy(self.uri)
        try:
            self.start("master", ["rosmaster", "--core", "-p", str(self.port)])
            self._wait_for_master(timeout=30.0)
            self.master.setParam("/local", "/use_sim_time", sim_time)
        except BaseException:
            self.close()
            raise

    def _wait_for_master(self, *, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while True:
            with contextlib.suppress(OSError):
                if self.master.getPid("/local")[0] == 1:
                    return
            if time.monotonic() > deadline or self.procs["master"].poll() is not None:
                raise RuntimeError(f"rosmaster did not start: {self.output('master')}")
            time.sleep(0.1)

    def start(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        """Start ``argv`` as ``name``, its output in ``work_dir/<name>.log``."""
        with open(self.work_dir / f"{name}.log", "wb") as log:
            proc = subprocess.Popen(argv, env=self.env, stdout=log, stderr=subprocess.STDOUT)
        self.procs[name] = proc
        return proc

    def node(self, name: str, kind: str, *args: str) -> subprocess.Popen[bytes]:
        """Start ``vinespray-ros <kind>`` (controller, sim) as node ``name`` with ROS ``args``."""
        argv = [sys.executable, "-m", "vinespray.ros.cli", kind, f"__name:={name}", *args]
        return self.start(name, argv)

    def output(self, name: str, *, tail: int = 3000) -> str:
        """The last ``tail`` characters ``name`` printed."""
        return (self.work_dir / f"{name}.log").read_text(errors="replace")[-tail:]

    def stop(self, name: str, *, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Stop ``name`` by its pid (``sig``, then SIGKILL after ``timeout`` [s]); exit code."""
        proc = self.procs[name]
        if proc.poll() is None:
            proc.send_signal(sig)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10.0)
        return int(proc.returncode)

    def close(self) -> None:
        """Stop every process, the last started first (the master last)."""
        for name in reversed(list(self.procs)):
            with contextlib.suppress(Exception):
                self.stop(name, timeout=10.0)

    def __enter__(self) -> LocalRos:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
