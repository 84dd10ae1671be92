"""Perception models of one simulator over several tasks (`[perception] train_tasks`): frames of
several demo sets share one label set, a detector trained on them records it and is asked for
each task's classes in it, and the pipeline trains them once for all those tasks."""

import dataclasses

import numpy as np
import pytest
from conftest import SMALL_IMAGE

from srg.context import RunContext
from srg.data.demos import record_demos
from srg.layout import Layout, tasks_key
from srg.perception.frames import load_frames
from srg.perception.grasp import LearnedDetector, prompted_ids
from srg.presets import PRESETS
from srg.tasks import TASKS, class_names_of

SMOKE = PRESETS.get("smoke")
# pickbig and the task with the most objects: the label sets and the padding differ
OTHER = max((t for t in TASKS.names() if t != "pickbig"), key=lambda t: len(TASKS.get(t).objects), default=None)
pytestmark = pytest.mark.skipif(OTHER is None, reason="one task registered")


@pytest.fixture(scope="module")
def two_sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("shared_perception")
    dirs = []
    for task in ("pickbig", OTHER):
        record_demos(task, "mujoco", 2, root / task, image_size=SMALL_IMAGE, progress=False)
        dirs.append(root / task)
    return root, dirs


def test_frames_of_several_tasks_share_one_label_set(two_sets):
    _, dirs = two_sets
    frames = load_frames(dirs, "train", 0.5, cameras=("front",))
    names = class_names_of(["pickbig", OTHER])
    assert frames.class_names == names and set(frames.task) == {"pickbig", OTHER}
    n_big, n_other = len(TASKS.get("pickbig").objects), len(TASKS.get(OTHER).objects)
    assert frames.boxes.shape[1] == max(n_big, n_other)
    for task, n in (("pickbig", n_big), (OTHER, n_other)):
        rows = frames.task == task
        assert [names[c] for c in frames.classes[rows][0, :n]] == list(TASKS.get(task).classes)
        assert (frames.classes[rows][:, n:] == -1).all() and np.isnan(frames.boxes[rows][:, n:]).all()
    assert len(set(frames.episode[frames.task == "pickbig"]) & set(frames.episode[frames.task == OTHER])) == 0
    # one task's frames read in another label set keep their objects' names
    alone = load_frames(dirs[1], "train", 0.5, cameras=("front",), class_names=names)
    assert [names[c] for c in alone.classes[0, :n_other]] == list(TASKS.get(OTHER).classes)
    with pytest.raises(ValueError, match="lacks"):
        load_frames(dirs, "train", 0.5, cameras=("front",), class_names=TASKS.get("pickbig").classes)


def test_a_detector_over_several_tasks_is_asked_for_each_tasks_classes_in_its_label_set(two_sets, tmp_path):
    from srg.perception.train import train_grasp

    _, dirs = two_sets
    frames = load_frames(dirs, "train", 0.5, cameras=("front",), every=3)
    train_grasp(frames, tmp_path, steps=2, batch=2, lr=1e-3, width=4, augment_prob=0.5, progress=False)
    det = LearnedDetector(tmp_path / "grasp_detector.pt")
    assert det.class_names == frames.class_names and det.net.n_classes == len(frames.class_names)
    for task_name in ("pickbig", OTHER):
        task = TASKS.get(task_name)
        state = task.initial_state(1_000_001)
        prompt = task.prompt_for(state)
        ids = prompted_ids(det.class_names, task, prompt)
        assert [det.class_names[i] for i in ids] == [task.classes[c] for c in task.prompted_classes(prompt)]
    # a detector without a label set (one task's, or the oracle on a task's own labels) is asked
    # in the task's own ids; a task the detector never saw is an error naming it
    task = TASKS.get(OTHER)
    prompt = task.prompt_for(task.initial_state(1_000_001))
    assert prompted_ids((), task, prompt) == task.prompted_classes(prompt)
    with pytest.raises(ValueError, match="not trained on"):
        prompted_ids(TASKS.get("pickbig").classes, task, prompt)


def test_the_pipeline_trains_shared_perception_once_for_all_its_tasks(tmp_path):
    shared = tuple(TASKS.names())
    preset = dataclasses.replace(SMOKE, name="smoke-sp",
                                 perception=dataclasses.replace(SMOKE.perception, train_tasks=shared))
    from srg.pipeline.stages import table1_stages

    layout = Layout("smoke-sp", tmp_path)
    stages, targets = table1_stages(RunContext.of(preset, layout.root), ["mujoco"], list(shared), ["full"], cores=2)
    by_name = {s.name: s for s in stages}
    trainings = [s for s in stages if s.kind == "perception"]
    assert sorted(s.name for s in trainings) == sorted(f"perception mujoco/{tasks_key(shared)}/{k}" for k in ("depth", "grasp"))
    assert all(set(s.deps) == {f"demos mujoco/{t}" for t in shared} for s in trainings)
    for task in shared:
        ev = by_name[f"perception-eval mujoco/{task}/grasp"]
        assert {s.name for s in trainings} <= set(ev.deps) and f"demos mujoco/{task}" in ev.deps
        assert {s.name for s in trainings} & set(by_name[f"sweep mujoco/{task}/full"].deps)
    assert layout.perception("mujoco", shared) == layout.task_runs("mujoco", tasks_key(shared)) / "perception"
