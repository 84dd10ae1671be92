"""The policy's training loop: outputs, resume equivalence, NaN guard (smoke preset, 2 demos)."""

import csv
import json

import pytest
import torch

from srg.context import RunContext
from srg.data.demos import record_demos
from srg.presets import PRESETS
from srg.train import load_policy, train_policy
from srg.variants import VARIANTS

from conftest import SMALL_IMAGE


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    d = tmp_path_factory.mktemp("policy_demos")
    record_demos("pickbig", "mujoco", 2, d, image_size=SMALL_IMAGE, progress=False)
    return d


def run(demos, out, variant="full", **kw):
    return train_policy("pickbig", "mujoco", VARIANTS.get(variant), RunContext.of(PRESETS.get("smoke")), seed=3,
                        out=out, demo_dir=demos, progress=False, **kw)


def test_training_writes_checkpoint_config_and_log(demos, tmp_path):
    r = run(demos, tmp_path / "full")
    assert r["steps"] == PRESETS.get("smoke").policy.steps
    rows = list(csv.DictReader(open(tmp_path / "full" / "train_log.csv")))
    assert [int(x["step"]) for x in rows] == list(range(r["steps"]))
    cfg = json.loads((tmp_path / "full" / "config.json").read_text())
    assert cfg["variant"]["name"] == "full" and cfg["provenance"]["git_commit"]
    assert cfg["device"] == ("cuda:0" if torch.cuda.is_available() else "cpu")  # --device auto
    policy = load_policy(tmp_path / "full" / "checkpoint.pt")
    assert policy.encoder.cfg.use_depth and policy.encoder.cfg.use_grasp_prompt


def test_resume_matches_an_uninterrupted_run(demos, tmp_path):
    run(demos, tmp_path / "straight")
    run(demos, tmp_path / "resumed", stop_after=2)
    with open(tmp_path / "resumed" / "train_log.csv", "a") as f:  # as if killed after logging a step
        f.write("2,0.5,0.001,10.0\n")                              # past the checkpoint
    run(demos, tmp_path / "resumed", resume=True)
    a = torch.load(tmp_path / "straight" / "checkpoint.pt", weights_only=True)
    b = torch.load(tmp_path / "resumed" / "checkpoint.pt", weights_only=True)
    assert a["step"] == b["step"]
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    rows = list(csv.DictReader(open(tmp_path / "resumed" / "train_log.csv")))
    assert [int(x["step"]) for x in rows] == list(range(a["step"]))


def test_nan_loss_stops_with_the_step(demos, tmp_path, monkeypatch):
    from srg.policy.policy import DiffusionPolicy

    def nan_forward(self, batch, generator=None):
        return torch.tensor(float("nan"), requires_grad=True), {}

    monkeypatch.setattr(DiffusionPolicy, "forward", nan_forward)
    with pytest.raises(FloatingPointError, match="at step 0"):
        run(demos, tmp_path / "nan", variant="dp")


def test_resume_of_a_complete_run_is_a_no_op_and_another_config_is_refused(demos, tmp_path):
    run(demos, tmp_path / "dp", variant="dp")
    before = (tmp_path / "dp" / "checkpoint.pt").read_bytes()
    again = run(demos, tmp_path / "dp", variant="dp", resume=True)
    assert again["up_to_date"] and (tmp_path / "dp" / "checkpoint.pt").read_bytes() == before
    with pytest.raises(ValueError, match="different policy, variant"):
        run(demos, tmp_path / "dp", variant="full", resume=True)
    # how many trainings the preset makes of each model is not part of this one, nor is a field
    # that a run's saved config predates
    import dataclasses

    smoke = PRESETS.get("smoke")
    more = dataclasses.replace(smoke, policy=dataclasses.replace(smoke.policy, train_seeds=3,
                                                                 train_seeds_of={"pickbig/dp": 5}))
    config = json.loads((tmp_path / "dp" / "config.json").read_text())
    del config["preset"]["policy"]["train_seeds_of"]
    (tmp_path / "dp" / "config.json").write_text(json.dumps(config))
    assert train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(more), seed=3, out=tmp_path / "dp",
                        demo_dir=demos, progress=False, resume=True)["up_to_date"]
    longer = dataclasses.replace(smoke, policy=dataclasses.replace(smoke.policy, steps=smoke.policy.steps + 1))
    with pytest.raises(ValueError, match="different .*schedule"):
        train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(longer), seed=3, out=tmp_path / "dp",
                     demo_dir=demos, progress=False, resume=True)


def test_bf16_autocast_trains_float32_weights(demos, tmp_path):
    import dataclasses

    smoke = PRESETS.get("smoke")
    bf16 = dataclasses.replace(smoke, policy=dataclasses.replace(smoke.policy, precision="bf16"))
    r = train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(bf16), seed=3, out=tmp_path / "bf16",
                     demo_dir=demos, progress=False)
    assert r["final_loss"] is not None and r["final_loss"] == r["final_loss"]  # finite, not NaN
    state = torch.load(tmp_path / "bf16" / "checkpoint.pt", weights_only=True)
    assert {k: v.dtype for k, v in state["model"].items() if v.is_floating_point() and v.dtype != torch.float32} == {}
    assert state["optimizer"]["state"]  # the optimiser stepped float32 master weights
    assert load_policy(tmp_path / "bf16" / "checkpoint.pt").trained_precision == "bf16"  # inference follows it
    del state["precision"]  # a checkpoint from before it carried its precision: read from its config
    torch.save(state, tmp_path / "bf16" / "checkpoint.pt")
    assert load_policy(tmp_path / "bf16" / "checkpoint.pt").trained_precision == "bf16"


def test_resume_without_a_checkpoint_is_an_error(demos, tmp_path):
    with pytest.raises(FileNotFoundError, match="--resume"):
        run(demos, tmp_path / "none", variant="dp", resume=True)


def test_two_process_gloo_ddp(demos, tmp_path):
    import os
    import subprocess
    import sys

    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_port=29613",
           "-m", "srg", "train", "--task", "pickbig", "--sim", "mujoco", "--variant", "dp", "--preset", "smoke",
           "--demos", str(demos), "--out", str(out), "--threads", "1", "--device", "cpu"]  # gloo
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    result = json.loads(p.stdout.strip().splitlines()[-1])
    assert result["world_size"] == 2 and (out / "checkpoint.pt").exists()
    assert json.loads((out / "config.json").read_text())["device"] == "cpu"
    rows = list(csv.DictReader(open(out / "train_log.csv")))
    assert len(rows) == PRESETS.get("smoke").policy.steps


def test_augment_windows_draws_once_per_window_and_leaves_the_rest_alone():
    from srg.perception import build_augmentation
    from srg.train import augment_windows

    frames = torch.rand(64, 2, 3, 12, 16)
    augment = build_augmentation("augfusion")
    out = augment_windows(augment, frames, 0.5, torch.Generator().manual_seed(0))
    changed = (out != frames).flatten(1).any(1)
    assert 10 < int(changed.sum()) < 54  # about half of the windows
    assert torch.equal(out[~changed], frames[~changed])
    # one draw per window: two identical frames stay identical after augmentation
    same = frames[:, :1].expand(-1, 2, -1, -1, -1).contiguous()
    out = augment_windows(augment, same, 1.0, torch.Generator().manual_seed(1))
    assert torch.equal(out[:, 0], out[:, 1]) and not torch.equal(out, same)
    again = augment_windows(augment, same, 1.0, torch.Generator().manual_seed(1))
    assert torch.equal(out, again)
    assert torch.equal(augment_windows(augment, frames, 0.0, torch.Generator().manual_seed(0)), frames)


def _run_config(variant_name: str) -> dict:
    import dataclasses

    from srg.train import build_policy

    v, preset = VARIANTS.get(variant_name), PRESETS.get("smoke")
    return json.loads(json.dumps({"task": "pickbig", "sim": "mujoco", "variant": dataclasses.asdict(v),
                                  "preset": dataclasses.asdict(preset), "seed": 0,
                                  "policy": build_policy(v, preset, n_prompts=2).cfg.to_dict()}))


def test_a_run_saved_before_the_depth_camera_and_augmentation_share_fields_resumes_only_if_the_same(tmp_path):
    from srg.train import _check_same_run

    def saved_without_new_fields(name):
        old = _run_config(name)
        old["variant"]["inputs"].pop("wrist_depth")
        old["variant"]["augmentation"].pop("prob")
        old["policy"]["encoder"].pop("depth_cameras")
        (tmp_path / "config.json").write_text(json.dumps(old))

    saved_without_new_fields("dp")  # neither field changes DP: it resumes
    _check_same_run(tmp_path, _run_config("dp"))
    for name in ("depth", "augfusion"):  # those read both depths / augmented every window
        saved_without_new_fields(name)
        with pytest.raises(ValueError, match="different .*variant"):
            _check_same_run(tmp_path, _run_config(name))


TWICE = """
import sys
from pathlib import Path
import torch
from srg.context import RunContext
from srg.presets import PRESETS
from srg.train import train_policy
from srg.variants import VARIANTS
torch.set_num_threads(1)
train_policy("pickbig", "mujoco", VARIANTS.get("full"), RunContext.of("smoke"), seed=11, out=Path(sys.argv[1]),
             demo_dir=Path(sys.argv[2]), progress=False)
"""


def test_the_same_model_trained_twice_is_the_same_model(demos, tmp_path):
    """Two processes, same commit, demos, seed and thread count: identical weights (and the depth
    student, trained twice, too)."""
    import subprocess
    import sys

    from srg.perception.frames import load_frames
    from srg.perception.train import train_depth
    from srg.training_kit import read_state

    for name in ("a", "b"):
        subprocess.run([sys.executable, "-c", TWICE, str(tmp_path / name), str(demos)], check=True, timeout=300,
                       capture_output=True)
    a, b = (read_state(tmp_path / n / "checkpoint.pt") for n in "ab")
    assert all(torch.equal(a[k][p], b[k][p]) for k in ("model", "ema") for p in a[k])
    config = json.loads((tmp_path / "a" / "config.json").read_text())
    assert config["torch_threads"] == 1 and config["deterministic_algorithms"] is True
    frames = load_frames(demos, "train", 0.5, every=3)
    for name in ("da", "db"):
        train_depth(frames, tmp_path / name, steps=3, batch=2, lr=1e-3, width=4, augment_prob=0.5, seed=2,
                    progress=False)
    da, db = (read_state(tmp_path / n / "depth_student.pt") for n in ("da", "db"))
    assert all(torch.equal(da["model"][p], db["model"][p]) for p in da["model"])
    # and the same bytes, so the harness's model hash calls them one model
    assert (tmp_path / "da" / "depth_student.pt").read_bytes() == (tmp_path / "db" / "depth_student.pt").read_bytes()
    assert (tmp_path / "a" / "checkpoint.pt").read_bytes() == (tmp_path / "b" / "checkpoint.pt").read_bytes()


def test_ema_update_is_the_per_tensor_average_and_copies_integer_buffers():
    import copy

    from srg.training_kit import EMA

    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(4, 3), torch.nn.BatchNorm1d(3))  # num_batches_tracked: an int
    ema = EMA(model, decay=0.9)
    expected = copy.deepcopy(ema.model.state_dict())
    for n in range(1, 4):
        with torch.no_grad():
            for p in model.parameters():
                p.add_(torch.randn_like(p))
        model.train()(torch.randn(5, 4))  # moves the running stats and the int counter
        ema.update(model)
        decay = min(0.9, (1 + n) / (10 + n))
        for k, v in model.state_dict().items():
            if v.dtype.is_floating_point:  # what a loop over the tensors computes
                expected[k].mul_(decay).add_(v, alpha=1 - decay)
            else:
                expected[k] = v.clone()
    for k, v in ema.model.state_dict().items():  # float32 rounding apart
        assert torch.allclose(v, expected[k], rtol=1e-6, atol=1e-7) if v.dtype.is_floating_point \
            else torch.equal(v, expected[k]), k
    assert ema.model.state_dict()["1.num_batches_tracked"] == 3


def test_the_phase_clock_times_every_phase_of_a_training_step(demos):
    from srg.train import setup_training
    from srg.training_kit import PhaseClock

    run = setup_training(VARIANTS.get("augfusion"), PRESETS.get("smoke"), demos)
    clock = PhaseClock()
    run.step(0, clock)
    assert set(clock.seconds) == {"data", "augmentation", "forward", "backward", "optimiser", "ema"}
    assert all(t > 0 for t in clock.seconds.values())


def test_a_policy_over_several_tasks_trains_on_all_their_demos_and_knows_each_prompt(demos, tmp_path):
    """A preset with `[policy] train_tasks` trains one policy on every listed task's demos, under
    their joined names, whichever of them `srg train --task` names; its prompt vocabulary holds
    each task's prompts, so each task's episodes get their own embedding."""
    import dataclasses
    import shutil

    from srg.layout import Layout
    from srg.tasks import TASKS

    other = next(t for t in TASKS.names() if t != "pickbig")
    smoke = PRESETS.get("smoke")
    preset = dataclasses.replace(smoke, name="smoke-shared",
                                 policy=dataclasses.replace(smoke.policy, train_tasks=("pickbig", other)))
    layout = Layout("smoke-shared", tmp_path)
    shutil.copytree(demos, layout.demos("mujoco", "pickbig"))
    record_demos(other, "mujoco", 1, layout.demos("mujoco", other), image_size=SMALL_IMAGE, progress=False)
    r = train_policy(other, "mujoco", VARIANTS.get("dp"), RunContext.of(preset, layout.root, device="cpu"),
                     progress=False)
    run_dir = layout.policy_run("mujoco", ("pickbig", other), "dp")
    assert r["out"] == str(run_dir) and run_dir.name == "dp" and run_dir.parent.name == f"pickbig+{other}"
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["task"] == f"pickbig+{other}" and len(cfg["demos"]) == 2
    policy = load_policy(run_dir / "checkpoint.pt")
    expected = {ep_prompt for d in cfg["demos"] for ep_prompt in _prompts_of(d)}
    assert set(policy.prompts) == expected and TASKS.get("pickbig").prompt in expected and len(expected) >= 2
    adapter = policy.adapter()
    ids = [adapter.prompt_id(p) for p in policy.prompts]
    assert len(set(ids)) == len(ids) and 0 not in ids  # each known prompt its own embedding


def _prompts_of(demo_dir):
    from srg.data.demos import load_demos

    return {ep["prompt"] for ep in load_demos(demo_dir).episodes}


def test_bfloat16_training_without_bfloat16_hardware_warns_before_it_starts(demos, tmp_path, monkeypatch):
    import dataclasses

    smoke = PRESETS.get("smoke")
    bf16 = dataclasses.replace(smoke, policy=dataclasses.replace(smoke.policy, precision="bf16"))
    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: {"cpu_name": "AMD EPYC"})
    with pytest.warns(RuntimeWarning, match="no AMX or AVX512-BF16"):
        train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(bf16, device="cpu"), seed=3,
                     out=tmp_path / "bf16", demo_dir=demos, progress=False, stop_after=1)
