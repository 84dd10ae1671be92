"""repro/probes/model_recordings.py: which recording of the demos each model learnt from."""

import json
import subprocess
import sys
from pathlib import Path

from conftest import load_repro_script

mr = load_repro_script("model_recordings")

COMMIT = "1dffeb9849039330c7e001939f127012d1ca1a6d"


def _log(path: Path, events: list[tuple[str, str, str]]) -> Path:
    path.write_text("".join(f"{at} {what:<8} {text}\n" for at, what, text in events))
    return path


def _cmd(name: str) -> str:
    return f"{name} on 1 core(s): python -m srg ..."


def _machine_starts(day: str, plan: str) -> list[tuple[str, str, str]]:
    """A pipeline started on a new machine: its plan, then the demos recorded there."""
    return [
        (f"{day}:00:00", "plan", plan),
        (f"{day}:00:00", "start", _cmd("demos mujoco/pickbig")),
        (f"{day}:02:00", "done", "demos mujoco/pickbig (2m00s)"),
    ]


def _events():
    """Two machines: the set recorded on each; a model trained on the first; one whose training
    was cut off by the move and began again on the second; one trained only on the second."""
    return [
        *_machine_starts("2026-12-17T18", "5 to run, 0 done: -"),
        ("2026-12-17T18:03:00", "start", _cmd("train mujoco/pickbig/dp")),
        ("2026-12-17T18:04:00", "start", _cmd("train mujoco/pickbig/depth")),
        ("2026-12-17T19:30:00", "done", "train mujoco/pickbig/dp (1h27m)"),
        ("2026-12-17T19:40:00", "alive", "train mujoco/pickbig/depth"),
        *_machine_starts("2026-12-18T10", "3 to run, 2 done: demos mujoco/pickbig"),
        ("2026-12-18T10:03:00", "start", _cmd("train mujoco/pickbig/depth")),
        ("2026-12-18T10:03:00", "start", _cmd("train mujoco/pickbig/full")),
        ("2026-12-18T11:30:00", "done", "train mujoco/pickbig/depth (1h27m)"),
        ("2026-12-18T11:31:00", "failed", "train mujoco/pickbig/full exit 1; log x"),
    ]


def _digest(at: str, commit: str = COMMIT, sha: str = "b" * 64) -> dict:
    return {"recorded_at": at, "machine": f"vm {at}", "cpu": {"model": "EPYC"},
            "sets": {"mujoco/pickbig": {"git_commit": commit, "sha256": sha}}}


def test_each_model_gets_the_recording_done_last_before_its_training_last_started(tmp_path):
    log = _log(tmp_path / "pipeline.log", _events())
    out = mr.model_recordings(log, [_digest("2026-12-18T10:20:00")], COMMIT[:7])
    assert out["models"]["mujoco/pickbig/dp"]["recording"] == 1
    # cut off by the move and trained again from its new start: the second recording
    assert out["models"]["mujoco/pickbig/depth"] == {
        "train_started": "2026-12-18T10:03:00", "train_done": "2026-12-18T11:30:00", "recording": 2}
    assert "mujoco/pickbig/full" not in out["models"]  # failed: not a trained model
    first, second = out["recordings"]["mujoco/pickbig"]
    assert first["models"] == ["mujoco/pickbig/dp"] and second["models"] == ["mujoco/pickbig/depth"]
    assert first["digest"] is None  # no record between the first recording and the second
    assert second["digest"]["recorded_at"] == "2026-12-18T10:20:00"
    assert first["same_as"] == [] and second["same_as"] == []


def test_recordings_with_the_same_digest_are_named_the_same(tmp_path):
    events = _events() + [("2026-12-19T09:00:00", "plan", "1 to run, 3 done: -"),
                          ("2026-12-19T09:02:00", "done", "demos mujoco/pickbig (2m00s)")]
    log = _log(tmp_path / "pipeline.log", events)
    records = [_digest("2026-12-17T18:10:00", sha="a" * 64), _digest("2026-12-18T10:20:00", sha="b" * 64),
               _digest("2026-12-19T09:30:00", sha="a" * 64)]
    first, second, third = mr.model_recordings(log, records, COMMIT)["recordings"]["mujoco/pickbig"]
    assert (first["same_as"], second["same_as"], third["same_as"]) == ([3], [], [1])


def test_a_digest_record_of_another_commit_or_before_the_recording_is_not_matched(tmp_path):
    log = _log(tmp_path / "pipeline.log", _events())
    records = [_digest("2026-12-17T17:00:00"), _digest("2026-12-18T10:20:00", commit="f" * 40)]
    out = mr.model_recordings(log, records, COMMIT)
    assert [r["digest"] for r in out["recordings"]["mujoco/pickbig"]] == [None, None]
    # without a commit to match, the other commit's record is the second recording's
    assert mr.model_recordings(log, records)["recordings"]["mujoco/pickbig"][1]["digest"]["sha256"] == "b" * 64


def test_a_training_without_a_recording_before_it_has_none(tmp_path):
    log = _log(tmp_path / "pipeline.log", [
        ("2026-12-17T18:00:00", "plan", "2 to run, 0 done: -"),
        ("2026-12-17T18:03:00", "start", _cmd("train pybullet/pickcup/dp/seed-1")),
        ("2026-12-17T19:30:00", "done", "train pybullet/pickcup/dp/seed-1 (1h27m)")])
    out = mr.model_recordings(log, [])
    assert out["models"]["pybullet/pickcup/dp/seed-1"]["recording"] is None and out["recordings"] == {}
    assert mr.set_of("pybullet/pickcup/dp/seed-1") == "pybullet/pickcup"


def test_cli_writes_the_json_and_refuses_a_missing_log(tmp_path):
    log = _log(tmp_path / "pipeline.log", _events())
    out = tmp_path / "out.json"
    script = Path(mr.__file__)
    ok = subprocess.run([sys.executable, str(script), "--log", str(log), "--digests", str(tmp_path / "none.json"),
                         "--out", str(out)], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    written = json.loads(out.read_text())
    assert written["models"]["mujoco/pickbig/dp"]["recording"] == 1 and "--log" in written["command"]
    assert json.loads(ok.stdout)["models_per_recording"] == {"mujoco/pickbig": [1, 1]}
    bad = subprocess.run([sys.executable, str(script), "--log", str(tmp_path / "missing.log"), "--out", str(out)],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "no event log" in bad.stderr
