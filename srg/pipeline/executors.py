"""Where the pipeline's stages run: processes of this machine (`LocalExecutor`, the default),
or Ray tasks on a cluster (`RayExecutor`), each with the cores the scheduler grants it.

Either way a stage is the same command line, its output appended to its log, and its handle
answers as a `subprocess.Popen` does (`poll`, `wait`, `terminate`, `kill`), so the scheduler,
its `done()` checks and its event log are one for both. On Ray the command runs on whichever
node has the cores, so every node must see the run's root at the same path (a shared
filesystem) and run the same Python at `sys.executable`; a cancelled task stops its command's
whole process group before it ends.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

STOP_SECONDS = 30.0  # a cancelled stage's command gets this long to stop on SIGTERM, then SIGKILL


class LocalExecutor:
    name = "local"

    def start(self, argv: list[str], log, cores: int) -> subprocess.Popen:
        return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def where(self, handle) -> str:
        return socket.gethostname()

    def close(self) -> None:
        pass


def _die_with_parent() -> None:
    """In the command's process, before it runs: SIGTERM when the task's worker dies (a forced
    cancel or a lost worker), so that no command outlives its task (Linux's PR_SET_PDEATHSIG)."""
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1: PR_SET_PDEATHSIG


def run_stage_command(argv: list[str], log_path: str) -> tuple[int, str]:
    """A stage's command on this node, its output appended to `log_path`: (exit code, node).
    Interrupted (a Ray cancel), it stops the command's process group and raises again; killed
    (a forced cancel), its command is sent SIGTERM by the kernel."""
    with open(log_path, "a", buffering=1) as log:
        process = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   start_new_session=True,
                                   preexec_fn=_die_with_parent if sys.platform == "linux" else None)
        try:
            while process.poll() is None:  # Python between waits, where Ray's cancel is raised
                time.sleep(0.2)
            return process.returncode, socket.gethostname()
        except BaseException:
            os.killpg(process.pid, signal.SIGTERM)
            try:
                process.wait(timeout=STOP_SECONDS)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
            raise


class RayStage:
    """A stage running as a Ray task, with Popen's answers."""

    def __init__(self, ray, ref):
        self.ray, self.ref = ray, ref
        self.returncode: int | None = None
        self.node: str | None = None
        self.stop_asked_at: float | None = None

    def poll(self) -> int | None:
        if self.returncode is None and self.ray.wait([self.ref], timeout=0)[0]:
            try:
                self.returncode, self.node = self.ray.get(self.ref)
            except self.ray.exceptions.TaskCancelledError:
                self.returncode = -signal.SIGTERM
            except self.ray.exceptions.RayError as e:  # its worker or node died, or the task raised
                self.returncode, self.node = 1, f"lost ({type(e).__name__})"
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if self.stop_asked_at is not None and time.monotonic() - self.stop_asked_at >= STOP_SECONDS:
                self.kill()  # the interrupt did not reach the task: end its worker (its command goes too)
                self.stop_asked_at = None
            if end is not None and time.monotonic() >= end:
                raise subprocess.TimeoutExpired("ray task", timeout)
            time.sleep(0.1)
        return self.returncode

    def terminate(self) -> None:
        self.ray.cancel(self.ref)  # KeyboardInterrupt in the task: it stops its command's group
        self.stop_asked_at = time.monotonic()

    def kill(self) -> None:
        self.ray.cancel(self.ref, force=True)

    def send_signal(self, sig: int) -> None:
        if sig == signal.SIGTERM:
            self.terminate()
        elif sig == signal.SIGKILL:
            self.kill()
        # other signals (SIGCONT after a stop request) have no meaning across Ray


class RayExecutor:
    """Stages as Ray tasks: on the cluster at `address`, else a local Ray of `cores` CPUs."""

    name = "ray"

    def __init__(self, address: str | None = None, cores: int | None = None):
        from srg.cluster import connect

        self.ray, self._started = connect(address, num_cpus=cores)
        self._remote = self.ray.remote(run_stage_command)

    def start(self, argv: list[str], log, cores: int) -> RayStage:
        log.flush()  # the header line the scheduler wrote, before the task appends
        ref = self._remote.options(num_cpus=cores, max_retries=0).remote(list(argv), str(Path(log.name).resolve()))
        return RayStage(self.ray, ref)

    def where(self, handle: RayStage) -> str:
        return handle.node or "unknown"

    def close(self) -> None:
        if self._started:
            self.ray.shutdown()
