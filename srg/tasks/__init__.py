"""Task registry: one file per task; tasks never import a physics engine."""

from srg.registry import Registry
from srg.tasks.base import EpisodeMonitor, ScriptedExpert, Task
from srg.tasks.pickbig import PickBig

TASKS: Registry[Task] = Registry("task")
TASKS.register("pickbig", PickBig())

__all__ = ["TASKS", "Task", "EpisodeMonitor", "ScriptedExpert"]
