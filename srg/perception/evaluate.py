"""`srg perception eval`: the depth provider and the grasp detector on held-out demo frames at
each of the ten exposures. Rows go to results/<preset>/<sim>/<task>/perception_{depth,grasp}.csv
(`Layout.perception_results`, written whole to a temporary file and renamed), with a JSON beside
it holding the rows, their provenance, the training records of the models measured (their
config, `training_images` included, and the commit that trained them) and the hash of their
weights (`weights_hash`), by which the pipeline knows whether the rows still describe the
models on disk."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
import torch

from srg.device import resolve_device
from srg.exposures import EXPOSURES_MS
from srg.files import atomic_open, write_json_atomic
from srg.perception import build_depth, build_detector
from srg.perception.depth import MAX_DEPTH, depth_metrics
from srg.perception.frames import CAMERAS, load_frames
from srg.perception.grasp import grasp_pose_from_box, wrap_half_turn
from srg.perception.train import exposed_batch
from srg.provenance import provenance
from srg.sim.scene import Intrinsics

BATCH = 64
POSITION_TOLERANCE_M = 0.01
ANGLE_TOLERANCE_DEG = 15.0
MIN_VISIBLE = 0.5  # grasp frames count only where at least half the target's grasp box is in view


def _write_csv(path: Path, rows: list[dict]) -> None:
    with atomic_open(path, newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _exposures(what: str):
    """The ten exposures, with a progress bar: each one is a pass over every held-out frame."""
    from tqdm import tqdm
    return tqdm(EXPOSURES_MS, desc=f"perception eval {what}", unit="exposure")


def _batches(n: int):
    for s in range(0, n, BATCH):
        yield np.arange(s, min(n, s + BATCH))


def evaluate_depth(frames, provider, rng_seed: int) -> list[dict]:
    rows = []
    depth = torch.from_numpy(frames.depth).unsqueeze(1)
    for t in _exposures("depth"):
        rng = np.random.default_rng(np.random.SeedSequence([rng_seed, int(t), 1]))
        preds = torch.empty_like(depth)
        for idx in _batches(len(frames)):
            rgb = exposed_batch(frames, idx, rng, exposures_ms=t)
            preds[idx] = provider.estimate(rgb, [CAMERAS[c] for c in frames.camera[idx]], oracle=depth[idx]).cpu()
        for c, cam in enumerate(CAMERAS):
            sel = frames.camera == c
            if sel.any():
                m = depth_metrics(preds[sel], depth[sel], MAX_DEPTH)
                rows.append({"camera": cam, "exposure_ms": t, "abs_rel": round(m["abs_rel"], 5),
                             "delta1": round(m["delta1"], 5), "frames": int(sel.sum()), "pixels": m["pixels"]})
    return rows


def evaluate_grasp(frames, detector, depth_provider, rng_seed: int) -> list[dict]:
    """Per exposure: detection rate, centre error (px), 3-D centre error after the 6-DoF
    conversion and angle error, and the share of frames within 1 cm and 15 degrees, of the box
    of each frame's target, the detector asked for what the frame's prompt asks for
    (`Task.prompted_classes`), as in a rollout. The 3-D reference is the label's box converted
    with the renderer's depth. The detector's own error uses the renderer's depth for the
    predicted box too (`*_oracle_depth`); the deployed pipeline converts the predicted box with
    the depth provider's estimate."""
    from srg.perception.grasp import prompted_ids
    from srg.tasks import TASKS

    fx, fy, cx, cy = frames.intrinsics[0]
    H, W = frames.rgb.shape[1:3]
    K = Intrinsics(fx, fy, cx, cy, W, H)
    T = frames.front_extrinsics
    target_boxes = frames.target_boxes()
    labels = np.concatenate([frames.boxes, frames.classes[:, :, None].astype(float)], axis=2)
    oracle_depth = torch.from_numpy(frames.depth).unsqueeze(1)
    ref = np.array([grasp_pose_from_box(target_boxes[i], frames.depth[i], K, T) for i in range(len(frames))])
    # frames are batched by task and prompt, so that each batch asks the detector one question, in
    # its label set (the frames' own, which the oracle's labels use, unless it has one)
    names = getattr(detector, "class_names", ()) or frames.class_names
    by_prompt = {(t, p): np.flatnonzero((frames.task == t) & (frames.prompt == p))
                 for t, p in sorted(set(zip(frames.task, frames.prompt)))}
    rows = []
    for t in _exposures("grasp"):
        rng = np.random.default_rng(np.random.SeedSequence([rng_seed, int(t), 2]))
        px_err, mm_err, mm_err_oracle, ang_err, ok, ok_oracle, detected = [], [], [], [], [], [], []
        for (task, prompt), idx in ((k, members[b]) for k, members in by_prompt.items()
                                    for b in _batches(len(members))):
            rgb = exposed_batch(frames, idx, rng, exposures_ms=t)
            est = depth_provider.estimate(rgb, ["front"] * len(idx), oracle=oracle_depth[idx]).cpu()
            det = detector.detect(rgb, est, prompted_ids(names, TASKS.get(task), prompt), labels=labels[idx])
            for j, i in enumerate(idx):
                hit = bool(det.detected[j])
                detected.append(hit)
                if not hit:
                    ok.append(False)
                    ok_oracle.append(False)
                    continue
                box = det.boxes[j]
                px_err.append(float(np.hypot(*(box[:2] - target_boxes[i, :2]))))
                a = abs(float(wrap_half_turn(box[4] - target_boxes[i, 4])))
                ang_err.append(np.degrees(a))
                e = np.linalg.norm(grasp_pose_from_box(box, est[j, 0].numpy(), K, T)[:3] - ref[i, :3])
                e_o = np.linalg.norm(grasp_pose_from_box(box, frames.depth[i], K, T)[:3] - ref[i, :3])
                mm_err.append(1000 * e)
                mm_err_oracle.append(1000 * e_o)
                angle_ok = np.degrees(a) <= ANGLE_TOLERANCE_DEG
                ok.append(bool(e <= POSITION_TOLERANCE_M and angle_ok))
                ok_oracle.append(bool(e_o <= POSITION_TOLERANCE_M and angle_ok))
        med = lambda v: round(float(np.median(v)), 3) if v else None
        rows.append({
            "exposure_ms": t, "frames": len(detected), "detection_rate": round(float(np.mean(detected)), 4),
            "centre_err_px": med(px_err), "centre_err_mm_oracle_depth": med(mm_err_oracle),
            "centre_err_mm": med(mm_err), "angle_err_deg": med(ang_err),
            "within_tol_oracle_depth": round(float(np.mean(ok_oracle)), 4), "within_tol": round(float(np.mean(ok)), 4),
        })
    return rows


def weights_hash(kind: str, perception_dir: Path, depth_provider: str = "student", detector: str = "learned") -> str:
    """sha256 (16 hex digits) of the trained weights one `kind` of evaluation reads."""
    import hashlib

    from srg.perception import weights_files

    h = hashlib.sha256()
    for path in weights_files(depth_provider, detector if kind == "grasp" else None, perception_dir):
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def training_records(kind: str, perception_dir: Path, depth_provider: str = "student",
                     detector: str = "learned") -> dict:
    """What `fit` recorded beside each trained weights file this evaluation reads (by file name)."""
    from srg.perception import weights_files

    records = {}
    for path in weights_files(depth_provider, detector if kind == "grasp" else None, perception_dir):
        record = path.with_suffix(".json")
        if record.exists():
            records[path.name] = json.loads(record.read_text())
    return records


def evaluate(kind: str, demo_dir: Path, perception_dir: Path, out: Path, preset, sim: str, seed: int = 0,
             depth_provider: str = "student", detector: str = "learned", device: str = "cpu") -> dict:
    """The perception models' held-out metrics at every exposure, run on `device` (they take
    host frames and move them there; their results come back to the host)."""
    t0 = time.perf_counter()
    p = preset.perception
    device = str(resolve_device(device))
    provider = build_depth(depth_provider, perception_dir, device=device)
    if kind == "depth":
        frames = load_frames(demo_dir, "eval", p.train_fraction, every=p.eval_every)
        rows = evaluate_depth(frames, provider, seed)
    else:
        frames = load_frames(demo_dir, "eval", p.train_fraction, cameras=("front",), every=p.eval_every)
        frames = frames.subset(np.flatnonzero(frames.target_visible() >= MIN_VISIBLE))
        det = build_detector(detector, perception_dir, seed=seed, device=device)
        rows = evaluate_grasp(frames, det, provider, seed)
    common = {"sim": sim, "preset": preset.name, "depth_provider": depth_provider}
    if kind == "grasp":
        common["detector"] = detector
    rows = [{**common, **r} for r in rows]
    path = Path(out)
    _write_csv(path, rows)
    write_json_atomic(path.with_suffix(".json"), {
        "rows": rows, "weights_hash": weights_hash(kind, perception_dir, depth_provider, detector),
        "models": training_records(kind, perception_dir, depth_provider, detector),
        "provenance": provenance(kind=kind, sim=sim, preset=preset.name, demos=str(demo_dir),
                                 perception_dir=str(perception_dir), seed=seed, depth_provider=depth_provider,
                                 detector=detector, eval_episodes_from=p.train_fraction, device=device)})
    return {"kind": kind, "out": str(path), "rows": rows, "wall_seconds": round(time.perf_counter() - t0, 1)}
