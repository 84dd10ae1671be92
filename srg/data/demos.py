"""Expert demonstrations on disk: one compressed .npz per episode plus a CSV manifest.

Per step (T steps, the observation before the action):
  front_rgb, wrist_rgb      (T, H, W, 3) uint8   raw renders at the nominal exposure, so any
                                                exposure can be applied later
  front_depth, wrist_depth  (T, H, W) float32   metres (stored as uint16 tenths of a millimetre)
  grasp_boxes               (T, n_obj, 5)       (x, y, w, h, theta) in the front camera
  grasp_visible             (T, n_obj)          fraction of each box showing its object
  ee_pose (T, 7), gripper (T, 1), joint_positions (T, 9), action (T, 8), object_poses (T, n_obj, 7)
Per episode: grasp_classes (n_obj,), object_names, target, task, sim, seed, placement,
prompt, intrinsics (2 cameras x fx fy cx cy), front_extrinsics (4, 4), tsr, grasp_attempts,
grasp_successes. No pickle anywhere: strings are stored as fixed-width unicode arrays.

Each episode file is written to a temporary name and renamed, and its manifest row is appended
and flushed only then, so a killed recording loses at most the episode in flight and a rerun
continues where it stopped.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srg.data.labels import grasp_labels
from srg.files import atomic_open, naming, write_json_atomic
from srg.provenance import provenance

DEPTH_SCALE = 1e-4  # metres per stored uint16 unit: 0.1 mm resolution up to 6.5 m
MANIFEST = "manifest.csv"
MANIFEST_FIELDS = ["episode", "file", "task", "sim", "seed", "placement", "steps", "tsr",
                   "grasp_attempts", "grasp_successes", "end_reason", "image_height", "image_width",
                   "wall_seconds"]
STEP_FIELDS = ["front_rgb", "wrist_rgb", "front_depth", "wrist_depth", "grasp_boxes", "grasp_visible",
               "ee_pose", "gripper", "joint_positions", "action", "object_poses"]
EPISODE_FIELDS = ["grasp_classes", "object_names", "target", "task", "sim", "seed", "placement", "prompt",
                  "intrinsics", "front_extrinsics", "tsr", "grasp_attempts", "grasp_successes"]


class DemoLoadError(RuntimeError):
    """An episode file that cannot be read; the message names the file."""


def episode_filename(index: int) -> str:
    return f"episode_{index:06d}.npz"


def _encode_depth(d: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(d / DEPTH_SCALE), 0, 65535).astype(np.uint16)


def record_episode(env, expert, seed: int) -> dict:
    """Reset `env` to `seed`, run one expert episode and return its arrays."""
    task, backend = env.task, env.backend
    steps = {k: [] for k in STEP_FIELDS}
    obs, info = env.reset(seed=seed)
    expert.reset(backend, env.initial_state.target)
    while True:
        boxes, classes, visible = grasp_labels(task, backend, env.frames["front"].seg, env.initial_state.present)
        action = expert.act(backend)
        steps["front_rgb"].append(env.frames["front"].rgb)
        steps["wrist_rgb"].append(env.frames["wrist"].rgb)
        steps["front_depth"].append(_encode_depth(obs["front_depth"]))
        steps["wrist_depth"].append(_encode_depth(obs["wrist_depth"]))
        steps["grasp_boxes"].append(boxes)
        steps["grasp_visible"].append(visible)
        steps["ee_pose"].append(obs["ee_pose"])
        steps["gripper"].append(obs["gripper"])
        steps["joint_positions"].append(backend.joint_positions().astype(np.float32))
        steps["action"].append(action)
        steps["object_poses"].append(np.array([np.concatenate(backend.body_pose(o.name)) for o in task.objects],
                                              np.float32))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    arrays = {k: np.stack(v) for k, v in steps.items()}
    intr = [backend.camera_intrinsics(c) for c in ("front", "wrist")]
    arrays.update(
        grasp_classes=classes, object_names=np.array([o.name for o in task.objects]), target=np.array(info["target"]),
        task=np.array(env.task_name), sim=np.array(env.sim_name), seed=np.array(info["seed"]),
        placement=np.array(info["placement"]), prompt=np.array(env.prompt),
        intrinsics=np.array([[k.fx, k.fy, k.cx, k.cy] for k in intr], np.float64),
        front_extrinsics=backend.camera_pose("front"), tsr=np.array(info["tsr"]),
        grasp_attempts=np.array(info["grasp_attempts"]), grasp_successes=np.array(info["grasp_successes"]),
    )
    arrays["_info"] = info
    return arrays


def save_episode(path: Path, arrays: dict) -> None:
    with atomic_open(path, "wb") as f:
        np.savez_compressed(f, **{k: v for k, v in arrays.items() if not k.startswith("_")})


def load_episode(path: Path) -> dict:
    """All fields of one episode (depth back in float32 metres); DemoLoadError if unreadable."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in STEP_FIELDS + EPISODE_FIELDS if k not in z.files]
            if missing:
                raise DemoLoadError(f"{path}: missing field(s) {missing}")
            data = {k: z[k] for k in z.files}
    except DemoLoadError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise DemoLoadError(f"{path}: cannot read episode ({type(e).__name__}: {e})") from e
    for k in ("front_depth", "wrist_depth"):
        data[k] = data[k].astype(np.float32) * np.float32(DEPTH_SCALE)
    for k in ("target", "task", "sim", "placement", "prompt"):
        data[k] = str(data[k])
    data["object_names"] = [str(v) for v in data["object_names"]]
    for k in ("seed", "tsr", "grasp_attempts", "grasp_successes"):
        data[k] = int(data[k])
    return data


def read_manifest(out_dir: Path) -> list[dict]:
    path = Path(out_dir) / MANIFEST
    if not path.exists():
        return []
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
    except (csv.Error, UnicodeDecodeError) as e:
        raise DemoLoadError(f"{path}: not a readable manifest ({e})") from None
    if rows and reader.fieldnames != MANIFEST_FIELDS:
        raise DemoLoadError(f"{path}: columns {reader.fieldnames} are not the manifest's {MANIFEST_FIELDS}")
    return rows


DIGEST = "digest.json"


def episode_arrays(path: Path):
    """(name, header, bytes) of each array of one episode file, by name: what a digest reads
    (the zip's own timestamps and compression do not count)."""
    with np.load(path, allow_pickle=False) as episode:
        for name in sorted(episode.files):
            array = np.ascontiguousarray(episode[name])
            yield name, f"{name}|{array.dtype.str}|{array.shape}|".encode(), array.tobytes()


def recording_digest(out_dir: Path) -> str:
    """The recording a demo set is: "sha256:" and the first 16 hex digits of the sha256 of its
    episodes' arrays in the manifest's order. Two recordings of one commit are the same data
    exactly when their digests are equal (they need not be: `results/checks/demo_digests.json`).
    Kept in digest.json beside the manifest, and taken again whenever the manifest has changed."""
    out_dir = Path(out_dir)
    manifest = (out_dir / MANIFEST).read_bytes()
    manifest_sha = hashlib.sha256(manifest).hexdigest()
    cached = out_dir / DIGEST
    if cached.exists():
        try:
            known = json.loads(cached.read_text())
            if known.get("manifest_sha256") == manifest_sha:
                return known["recording"]
        except (ValueError, KeyError, TypeError):
            pass  # an unreadable cache is taken again
    whole = hashlib.sha256()
    rows = read_manifest(out_dir)
    for row in rows:
        for _, head, data in episode_arrays(out_dir / row["file"]):
            whole.update(head)
            whole.update(data)
    recording = f"sha256:{whole.hexdigest()[:16]}"
    write_json_atomic(cached, {"recording": recording, "sha256": whole.hexdigest(), "episodes": len(rows),
                               "manifest_sha256": manifest_sha})
    return recording


@dataclass
class DemoSet:
    episodes: list[dict]
    errors: list[DemoLoadError]


def load_demos(out_dir: Path, only_successful: bool = True, strict: bool = True) -> DemoSet:
    """Every episode the manifest lists. An episode that cannot be read (a truncated file, a
    manifest row whose file is gone) is an error naming all of them, since training on the rest
    would change the data set without a word; with strict=False they are listed in `errors`
    and the rest load."""
    episodes, errors = [], []
    for row in read_manifest(out_dir):
        if only_successful and row["tsr"] != "1":
            continue
        try:
            episodes.append(load_episode(Path(out_dir) / row["file"]))
        except DemoLoadError as e:
            errors.append(e)
    if errors and strict:
        raise DemoLoadError(f"{len(errors)} demo episode(s) under {out_dir} cannot be read: "
                            + "; ".join(str(e) for e in errors[:5]) + ("; ..." if len(errors) > 5 else "")
                            + "; `srg demos` records them again")
    return DemoSet(episodes, errors)


def _forget_unreadable(out_dir: Path) -> list[int]:
    """Drop the manifest rows whose episode cannot be read (and their files), so that they are
    recorded again; returns their episode indices."""
    rows = read_manifest(out_dir)
    bad = []
    for row in rows:
        try:
            load_episode(Path(out_dir) / row["file"])
        except DemoLoadError:
            bad.append(row)
    if bad:
        with atomic_open(Path(out_dir) / MANIFEST, newline="") as f:
            w = csv.DictWriter(f, fieldnames=MANIFEST_FIELDS)
            w.writeheader()
            w.writerows(r for r in rows if r not in bad)
        for row in bad:
            (Path(out_dir) / row["file"]).unlink(missing_ok=True)
    return [int(r["episode"]) for r in bad]


def record_demos(task: str, sim: str, episodes: int, out_dir: Path, image_size=(120, 160), first_seed: int = 0,
                 progress: bool = True) -> dict:
    """Record `episodes` expert episodes (seeds first_seed, first_seed + 1, ...) into `out_dir`,
    skipping those already in its manifest."""
    from tqdm import tqdm

    from srg.env import make_env

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rerecorded = _forget_unreadable(out_dir)
    done = {int(r["episode"]) for r in read_manifest(out_dir)}
    manifest_path = out_dir / MANIFEST
    new_file = not manifest_path.exists()
    env = make_env(task, sim, image_size=image_size, record_segmentation=True)
    write_json_atomic(out_dir / "provenance.json", provenance(
        task=task, sim=sim, image_size=list(image_size), first_seed=first_seed,
        physics=env.backend.physics_parameters()))
    t_start = time.perf_counter()
    try:
        with naming(manifest_path), open(manifest_path, "a", newline="") as mf:
            writer = csv.DictWriter(mf, fieldnames=MANIFEST_FIELDS)
            if new_file:
                writer.writeheader()
            todo = [i for i in range(episodes) if i not in done]
            for i in tqdm(todo, desc=f"demos {task}/{sim}", disable=not progress, unit="ep"):
                seed = first_seed + i
                t0 = time.perf_counter()
                expert = env.task.expert(np.random.default_rng(np.random.SeedSequence([seed, 31])))
                arrays = record_episode(env, expert, seed)
                info = arrays["_info"]
                save_episode(out_dir / episode_filename(i), arrays)
                writer.writerow({
                    "episode": i, "file": episode_filename(i), "task": task, "sim": sim, "seed": seed,
                    "placement": info["placement"], "steps": len(arrays["action"]), "tsr": info["tsr"],
                    "grasp_attempts": info["grasp_attempts"], "grasp_successes": info["grasp_successes"],
                    "end_reason": info["end_reason"], "image_height": image_size[0], "image_width": image_size[1],
                    "wall_seconds": round(time.perf_counter() - t0, 3),
                })
                mf.flush()
                os.fsync(mf.fileno())
    finally:
        env.close()
    rows = read_manifest(out_dir)
    wall = round(time.perf_counter() - t_start, 2)
    loaded = load_demos(out_dir, only_successful=False, strict=False)  # read everything back: nothing silently broken
    recording = recording_digest(out_dir) if not loaded.errors else None
    return {"task": task, "sim": sim, "episodes": len(rows), "recorded": len(todo), "recorded_again": rerecorded,
            "recording": recording,
            "tsr": float(np.mean([r["tsr"] == "1" for r in rows])) if rows else 0.0,
            "steps": int(sum(int(r["steps"]) for r in rows)), "loaded_back": len(loaded.episodes),
            "load_errors": [str(e) for e in loaded.errors], "wall_seconds": wall, "out": str(out_dir)}
