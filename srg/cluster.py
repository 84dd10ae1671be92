"""The sweep's episodes on a Ray cluster: `srg eval --backend ray [--address ADDRESS]`.

The local backend (`srg.eval.run_cells`) runs a sweep in spawn processes on this machine; this
one runs the same episodes in Ray actors, each with its own simulator, renderer and models on
one torch thread (`srg.rollout.build_worker`, the same code a local worker runs), so a cell's row
is the same whichever backend ran it. Each actor declares what it uses: one CPU, and a share
of a GPU when the networks run on one. The driver (this process) hands out one cell per actor
at a time and appends each row through the same resumable store the moment it arrives, so a
sweep stopped at any point keeps every written row and a rerun skips them.

Failures are bounded as the local pool's are: an actor that dies (its node lost, killed, out of
memory) is replaced and its cell runs again, at most `MAX_POOL_RESTARTS` times in all; an
episode that raises runs again, `MAX_CELL_FAILURES` times at most; then an `EvalError` names
what failed.

Ray is an optional extra (`pip install -e '.[cluster]'`), imported only here and only when the
backend is asked for. Every node needs this package installed (the same commit) and a headless
renderer (MUJOCO_GL, passed on to the actors). A local Ray started here runs its workers at
normal priority; a cluster's nodes keep what `ray start` gave them (Ray's default niceness is
15: start the nodes with RAY_worker_niceness=0 where other work shares them).
"""

from __future__ import annotations

import os

from srg.registry import check_choice

BACKENDS = ("local", "ray")
INSTALL_HINT = "the ray backend needs Ray: pip install -e '.[cluster]'"
RENDER_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM")  # what a node's actors render with
WORKER_NICENESS_ENV = "RAY_worker_niceness"  # read by the raylet a local Ray starts
AUTH_MODE_ENV = "RAY_AUTH_MODE"  # Ray's client authentication: "token" (its default, unset) or "disabled"


class ClusterError(RuntimeError):
    pass


def check_backend(name: str) -> str:
    return check_choice(name, BACKENDS, "--backend")


def import_ray():
    try:
        import ray
    except ImportError as e:
        raise ClusterError(f"{INSTALL_HINT} ({e})") from None
    return ray


def _require_token_auth() -> None:
    """A Ray that srg starts asks every client for its token: its servers listen on the node's
    network address (ray.init turns a loopback address into it), and without the token anyone
    who reaches that address could run code in it."""
    # set here it would reach the servers Ray starts and not the driver's client, which read its
    # configuration when ray was imported: only a choice against it is refused
    mode = os.environ.get(AUTH_MODE_ENV, "token")
    if mode != "token":
        raise ClusterError(f"{AUTH_MODE_ENV}={mode}: srg starts a local Ray only with token authentication, since "
                           "its servers listen on this machine's network address; unset it, or start a Ray you "
                           "secure yourself and pass --address")


def connect(address: str | None = None, num_cpus: int | None = None):
    """Ray, initialised: the running session if there is one, else the cluster at `address`
    (`auto`: the one this node belongs to), else a local one with `num_cpus` CPUs. Returns
    (ray, whether this call started it, so that the caller shuts down only what it started)."""
    ray = import_ray()
    if ray.is_initialized():
        return ray, False
    env_vars = {k: os.environ[k] for k in RENDER_ENV if k in os.environ}
    kwargs = dict(runtime_env={"env_vars": env_vars}, include_dashboard=False, log_to_driver=False)
    try:
        if address:
            ray.init(address=address, **kwargs)
        else:
            # Ray runs its workers at niceness 15, as background work; here they are the work, and
            # beside any busy process (a training) they would all but stop
            os.environ.setdefault(WORKER_NICENESS_ENV, "0")
            _require_token_auth()
            ray.init(num_cpus=num_cpus, **kwargs)
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise ClusterError(f"cannot start or reach Ray{f' at {address}' if address else ''}: {e}") from e
    return ray, True


def gpu_share(ray, device: str, workers: int) -> float:
    """The GPU each actor asks for: none when the networks run on the CPU (or the cluster has no
    GPU), else the cluster's GPUs shared evenly among the actors, one at most."""
    name = (device or "auto").strip().lower()
    gpus = float(ray.cluster_resources().get("GPU", 0.0))
    if name == "cpu" or gpus == 0:
        if name.startswith("cuda"):
            raise ClusterError(f"--device {device}: the Ray cluster has no GPU")
        return 0.0
    return min(1.0, gpus / workers)


def _actor_class(ray):
    @ray.remote
    class EpisodeWorker:
        """One simulator, renderer and model, as a local sweep worker holds them."""

        def __init__(self, spec, device: str):
            import torch

            from srg.rollout import build_worker

            torch.set_num_threads(1)
            self.worker = build_worker(spec, device)

        def run(self, cell):
            from srg.recording import cell_recorder
            from srg.rollout import run_cell

            return run_cell(self.worker, cell, cell_recorder(self.worker["spec"], *cell))

    return EpisodeWorker


def run_cells_ray(spec, cells: list, workers: int, on_outcome, address: str | None = None,
                  device: str = "auto") -> None:
    """`srg.eval.run_cells` on Ray actors: every cell run, `on_outcome(exposure_ms, trial,
    outcome)` called in this process as each episode ends."""
    from srg.context import EvalError
    from srg.rollout import MAX_CELL_FAILURES, MAX_POOL_RESTARTS

    ray, started = connect(address, num_cpus=workers)
    from ray.exceptions import RayActorError, RayTaskError

    actors = []  # every actor started, killed at the end
    try:
        gpu = gpu_share(ray, device, workers)
        actor_device = "cuda" if gpu else "cpu"  # Ray makes an actor's GPU its cuda:0
        worker_class = _actor_class(ray).options(num_cpus=1, num_gpus=gpu, max_restarts=0)

        def new_actor():
            actors.append(worker_class.remote(spec, actor_device))
            return actors[-1]

        idle = [new_actor() for _ in range(min(workers, len(cells)))]
        queue, running, failures, restarts = list(cells), {}, {}, 0
        while queue or running:
            while queue and idle:
                actor, cell = idle.pop(), queue.pop(0)
                running[actor.run.remote(cell)] = (actor, cell)
            (ref,), _ = ray.wait(list(running), num_returns=1)
            actor, cell = running.pop(ref)
            try:
                exposure_ms, trial, outcome = ray.get(ref)
            except RayActorError as e:  # the actor is gone: a new one takes its place
                restarts += 1
                if restarts > MAX_POOL_RESTARTS:
                    raise EvalError(f"Ray actors died {restarts} times ({e}); every episode that ended is "
                                    "written, a rerun continues from there") from e
                queue.insert(0, cell)
                idle.append(new_actor())
                continue
            except RayTaskError as e:  # the episode raised in its actor
                failures[cell] = failures.get(cell, 0) + 1
                if failures[cell] >= MAX_CELL_FAILURES:
                    raise EvalError(f"the episode at {cell[0]:g} ms, trial {cell[1]} failed {failures[cell]} "
                                    f"times on Ray: {e.cause if getattr(e, 'cause', None) else e}") from e
                queue.append(cell)
                idle.append(actor)
                continue
            idle.append(actor)
            on_outcome(exposure_ms, trial, outcome)
    finally:
        for actor in actors:
            ray.kill(actor)
        if started:
            ray.shutdown()
