"""End to end at toy scale: demos -> train-depth -> train-grasp -> eval, through the CLI code."""

import csv
import json

import numpy as np
import pytest
import torch
from conftest import SMALL_IMAGE

from srg.data.demos import record_demos
from srg.exposures import EXPOSURES_MS
from srg.perception.evaluate import evaluate
from srg.perception.frames import load_frames
from srg.perception.train import train_depth, train_grasp
from srg.presets import PRESETS


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("perception")
    demos = root / "demos"
    record_demos("pickbig", "mujoco", 2, demos, image_size=SMALL_IMAGE, progress=False)
    p = PRESETS.get("smoke").perception
    train = load_frames(demos, "train", p.train_fraction, every=3)
    assert set(train.episode) == {0} and len(train) > 0
    d = train_depth(train, root / "perception", steps=6, batch=2, lr=1e-3, width=4, augment_prob=0.5, progress=False)
    front = load_frames(demos, "train", p.train_fraction, cameras=("front",), every=3)
    g = train_grasp(front, root / "perception", steps=6, batch=2, lr=1e-3, width=4, augment_prob=0.5, progress=False)
    return root, demos, d, g


def test_training_writes_checkpoints_configs_and_logs(trained):
    root, _, d, g = trained
    for name in ("depth_student", "grasp_detector"):
        assert (root / "perception" / f"{name}.pt").exists()
        assert (root / "perception" / f"{name}.json").exists()
        rows = list(csv.DictReader(open(root / "perception" / f"{name}_train_log.csv")))
        assert rows[-1]["step"] == "5"
    assert np.isfinite(d["final_loss"]) and np.isfinite(g["final_loss"])


def test_the_frozen_perception_graphs_compute_what_the_networks_do(trained):
    from srg.perception import build_depth, build_detector
    from srg.perception.depth import input_planes
    from srg.perception.grasp import decode, detector_inputs

    root = trained[0]
    depth, detector = build_depth("student", root / "perception"), build_detector("learned", root / "perception")
    rgb = torch.rand(2, 3, *SMALL_IMAGE, generator=torch.Generator().manual_seed(0))
    for batch in (rgb[:1], rgb):  # each batch size is its own graph
        estimated = depth.estimate(batch, ["front"] * len(batch))
        with torch.no_grad():
            assert torch.allclose(estimated, torch.exp(depth.net(input_planes(batch, ["front"] * len(batch)))),
                                  rtol=1e-5)
            eager = decode(*detector.net(detector_inputs(batch, estimated)), (0,))
        frozen = detector.detect(batch, estimated, (0,))
        assert np.allclose(frozen.boxes, eager.boxes, atol=1e-4, equal_nan=True) and np.allclose(frozen.scores, eager.scores, atol=1e-5)
    assert len(depth.graphs) == len(detector.graphs) == 2


@pytest.mark.parametrize("kind", ["depth", "grasp"])
def test_eval_writes_a_row_per_exposure(trained, kind):
    root, demos, *_ = trained
    out = evaluate(kind, demos, root / "perception", root / "results" / f"perception_{kind}.csv",
                   PRESETS.get("smoke"), "mujoco")
    rows = list(csv.DictReader(open(root / "results" / f"perception_{kind}.csv")))
    exposures = sorted({int(r["exposure_ms"]) for r in rows})
    assert exposures == list(EXPOSURES_MS) and len(out["rows"]) == len(rows)
    models = json.loads((root / "results" / f"perception_{kind}.json").read_text())["models"]
    expected = {"depth_student.pt"} | ({"grasp_detector.pt"} if kind == "grasp" else set())
    assert set(models) == expected
    assert all(m["training_images"] == "nominal" and m["provenance"]["git_commit"] for m in models.values())
    if kind == "depth":
        assert {r["camera"] for r in rows} == {"front", "wrist"}
        assert all(float(r["abs_rel"]) >= 0 for r in rows)
    else:
        assert all(0 <= float(r["detection_rate"]) <= 1 for r in rows)


def test_oracle_perception_is_exact(trained):
    """With the oracle depth and the oracle detector the pipeline reproduces the labels."""
    root, demos, *_ = trained
    depth = evaluate("depth", demos, root / "perception", root / "oracle", PRESETS.get("smoke"), "mujoco",
                     depth_provider="oracle")
    assert all(r["abs_rel"] == 0 and r["delta1"] == 1 for r in depth["rows"])
    grasp = evaluate("grasp", demos, root / "perception", root / "oracle", PRESETS.get("smoke"), "mujoco",
                     depth_provider="oracle", detector="oracle")
    assert all(r["within_tol"] == 1 and r["centre_err_px"] == 0 for r in grasp["rows"])


def test_perception_trains_on_nominal_frames_unless_the_ablation_asks():
    import numpy as np

    from srg.perception.train import EXPOSURE_RANGE_MS, training_exposures
    from srg.presets import PRESETS

    rng = np.random.default_rng(0)
    assert np.all(training_exposures("nominal", 64, rng) == 100.0)
    sweep = training_exposures("exposure_sweep", 64, rng)
    assert EXPOSURE_RANGE_MS[0] <= sweep.min() and sweep.max() <= EXPOSURE_RANGE_MS[1] and sweep.std() > 10
    with pytest.raises(ValueError, match="nominal"):
        training_exposures("all", 4, rng)
    # only an ablation preset, one that names the preset it changes, may train on the test range
    own = [PRESETS.get(n) for n in PRESETS.names() if not PRESETS.get(n).extends]
    assert own and all(p.perception.training_images == "nominal" for p in own)


def test_perception_trains_under_bf16_autocast_with_float32_weights(tmp_path):
    from srg.perception.train import train_depth

    demos = tmp_path / "demos"
    record_demos("pickbig", "mujoco", 1, demos, image_size=(60, 80), progress=False)
    frames = load_frames(demos, "train", 1.0)
    out = train_depth(frames, tmp_path / "p", steps=3, batch=2, lr=1e-3, width=8, augment_prob=0.5,
                      precision="bf16", progress=False)
    assert np.isfinite(out["final_loss"])
    state = torch.load(tmp_path / "p" / "depth_student.pt", weights_only=True)
    assert all(t.dtype == torch.float32 for t in state["model"].values() if t.is_floating_point())
    assert json.loads((tmp_path / "p" / "depth_student.json").read_text())["precision"] == "bf16"


def test_a_killed_perception_training_resumes_to_the_weights_of_an_uninterrupted_one(tmp_path, monkeypatch):
    import srg.perception.train as training

    demos = tmp_path / "demos"
    record_demos("pickbig", "mujoco", 1, demos, image_size=SMALL_IMAGE, progress=False)
    frames = load_frames(demos, "train", 1.0, every=3)
    toy = dict(steps=7, batch=2, lr=1e-3, width=4, augment_prob=0.5, seed=3, progress=False)
    monkeypatch.setattr(training, "RESUME_EVERY", 2)
    whole = train_depth(frames, tmp_path / "whole", **toy)
    assert whole["resumed_from_step"] == 0 and not (tmp_path / "whole" / "depth_student.resume.pt").exists()

    real_step = training.optimizer_step

    def killed_at_5(loss, model, opt, sched, ema, what, step, clock):
        if step == 5:
            raise KeyboardInterrupt  # the machine goes away mid-training
        return real_step(loss, model, opt, sched, ema, what, step, clock)

    monkeypatch.setattr(training, "optimizer_step", killed_at_5)
    with pytest.raises(KeyboardInterrupt):
        train_depth(frames, tmp_path / "killed", **toy)
    assert (tmp_path / "killed" / "depth_student.resume.pt").exists()
    assert not (tmp_path / "killed" / "depth_student.pt").exists()  # the pipeline sees it not done
    monkeypatch.setattr(training, "optimizer_step", real_step)
    resumed = train_depth(frames, tmp_path / "killed", **toy)
    assert resumed["resumed_from_step"] == 4  # the last state, after steps 0-3
    assert (tmp_path / "killed" / "depth_student.pt").read_bytes() == (tmp_path / "whole" / "depth_student.pt").read_bytes()
    assert not (tmp_path / "killed" / "depth_student.resume.pt").exists()
    logs = {n: [r["step"] for r in csv.DictReader(open(tmp_path / n / "depth_student_train_log.csv"))]
            for n in ("whole", "killed")}
    assert logs["killed"] == logs["whole"]  # no step logged twice

    with pytest.raises(KeyboardInterrupt):  # a state left by another training is not continued
        monkeypatch.setattr(training, "optimizer_step", killed_at_5)
        train_depth(frames, tmp_path / "other", **toy)
    monkeypatch.setattr(training, "optimizer_step", real_step)
    assert train_depth(frames, tmp_path / "other", **{**toy, "lr": 2e-3})["resumed_from_step"] == 0
