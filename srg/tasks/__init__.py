"""The task registry. Every module of this package that defines a task registers it where it is
defined (`@register_task`); importing `srg.tasks` imports them all, and the modules (or `.py`
files) named in the `SRG_TASKS` environment variable (separated by the path separator), so a
task is added as one module, and spawned sweep workers, which inherit the environment, find the
same tasks. Tasks never import a physics engine."""

from __future__ import annotations

import importlib
import importlib.util
import os
import pkgutil
import sys
from pathlib import Path

from srg.tasks.expert import ScriptedExpert
from srg.tasks.monitor import END_REASONS, EpisodeMonitor
from srg.tasks.task import TASKS, InitialState, Placement, Task, register_task

_INFRASTRUCTURE = {"task", "grasps", "monitor", "expert"}


def _import_file(path: Path) -> None:
    name = f"srg_task_{path.stem}"
    if name in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"SRG_TASKS: cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)


def load_task_modules() -> None:
    """Import this package's task modules and those named in SRG_TASKS (idempotent)."""
    for info in pkgutil.iter_modules(__path__):
        if info.name not in _INFRASTRUCTURE:
            importlib.import_module(f"{__name__}.{info.name}")
    for entry in filter(None, os.environ.get("SRG_TASKS", "").split(os.pathsep)):
        if entry.endswith(".py"):
            _import_file(Path(entry).resolve())
        else:
            importlib.import_module(entry)


load_task_modules()


def class_names_of(tasks) -> tuple[str, ...]:
    """One detector's label set over several tasks: each task's `classes` in turn, each once."""
    return tuple(dict.fromkeys(c for t in tasks for c in TASKS.get(t).classes))

__all__ = ["TASKS", "Task", "Placement", "InitialState", "register_task", "EpisodeMonitor", "ScriptedExpert",
           "END_REASONS", "load_task_modules", "class_names_of"]
