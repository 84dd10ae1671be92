"""Demo recordings as an input of record: a demo set's digest, the one every training records,
the refusal of a model learning from another recording than its peers', and the report's mark
on the comparisons across recordings."""

import json
import subprocess
import sys

import pytest

from srg.context import RunContext
from srg.data.demos import DIGEST, record_demos, recording_digest
from srg.eval import sweep
from srg.presets import PRESETS
from srg.recordings import RecordingError, run_recording
from srg.report.table1 import report
from srg.tasks import TASKS
from srg.train import train_policy
from srg.variants import VARIANTS

SIM = "mujoco"
TASK = TASKS.names()[0]
# variants that read no trained perception model: they sweep without one
PLAIN = [v for v in VARIANTS.names() if not VARIANTS.get(v).reads.trained_perception]


@pytest.fixture(scope="module")
def two_recordings(tmp_path_factory):
    """Two demo sets of the same task that are different data (other seeds)."""
    root = tmp_path_factory.mktemp("recordings")
    size = PRESETS.get("smoke").image_size
    a = record_demos(TASK, SIM, 1, root / "a", image_size=size, first_seed=0, progress=False)
    b = record_demos(TASK, SIM, 1, root / "b", image_size=size, first_seed=7, progress=False)
    return root / "a", root / "b", a["recording"], b["recording"]


def test_a_recording_is_the_digest_of_its_arrays_and_kept_until_its_manifest_changes(two_recordings, tmp_path):
    a, b, rec_a, rec_b = two_recordings
    assert rec_a.startswith("sha256:") and rec_a != rec_b
    assert recording_digest(a) == rec_a == json.loads((a / DIGEST).read_text())["recording"]
    (a / DIGEST).write_text("{not json")  # a damaged record is taken again, not trusted
    assert recording_digest(a) == rec_a
    again = record_demos(TASK, SIM, 1, tmp_path / "again", image_size=PRESETS.get("smoke").image_size,
                         first_seed=0, progress=False)
    assert again["recording"] == rec_a  # the same seeds on the same machine: the same data


def test_models_of_one_task_must_learn_from_one_recording(two_recordings, tmp_path):
    if len(PLAIN) < 2:
        pytest.skip("needs two variants that read no trained perception model")
    a, b, rec_a, rec_b = two_recordings
    ctx = RunContext.of("smoke", tmp_path)
    first, second = PLAIN[:2]
    train_policy(TASK, SIM, VARIANTS.get(first), ctx, demo_dir=a, progress=False, stop_after=1)
    assert run_recording(ctx.layout.policy_run(SIM, TASK, first)) == rec_a
    with pytest.raises(RecordingError, match=f"{first} learnt from {rec_a}.*--allow-other-recording"):
        train_policy(TASK, SIM, VARIANTS.get(second), ctx, demo_dir=b, progress=False, stop_after=1)
    # its own first steps count too: a resumed run must go on from the recording it started on
    with pytest.raises(RecordingError, match=f"its own first steps learnt from {rec_a}"):
        train_policy(TASK, SIM, VARIANTS.get(first), ctx, demo_dir=b, progress=False, stop_after=2, resume=True,
                     allow_other_recording=False)
    with pytest.warns(RuntimeWarning, match="allow-other-recording"):
        train_policy(TASK, SIM, VARIANTS.get(second), ctx, demo_dir=b, progress=False, stop_after=1,
                     allow_other_recording=True)
    assert run_recording(ctx.layout.policy_run(SIM, TASK, second)) == rec_b

    for v in (first, second):
        sweep(TASK, SIM, v, ctx, exposures=[100], trials=1, workers=1, progress=False, allow_partial=True)
    table = report(ctx, SIM)["table"]
    text = open(table).read()
    marks = text.split("## Demo recordings")[1].split("\n## ")[0]
    assert "⚠" in marks and rec_a in marks and rec_b in marks
    claims = open(ctx.layout.report(SIM) / "claims.md").read()
    assert "Demo recordings" in claims


def test_the_command_line_refuses_and_names_the_flag(two_recordings, tmp_path):
    if len(PLAIN) < 2:
        pytest.skip("needs two variants that read no trained perception model")
    a, b, rec_a, _ = two_recordings
    ctx = RunContext.of("smoke", tmp_path)
    train_policy(TASK, SIM, VARIANTS.get(PLAIN[0]), ctx, demo_dir=a, progress=False, stop_after=1)
    p = subprocess.run([sys.executable, "-m", "srg", "train", "--task", TASK, "--sim", SIM, "--variant", PLAIN[1],
                        "--preset", "smoke", "--root", str(tmp_path), "--demos", str(b), "--device", "cpu"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode != 0 and "--allow-other-recording" in p.stderr and rec_a in p.stderr
    assert len([line for line in p.stderr.splitlines() if line.startswith("srg train: error")]) == 1


def test_the_pipeline_hands_the_permission_to_every_training(tmp_path):
    from srg.pipeline.stages import table1_stages

    ctx = RunContext.of("smoke", tmp_path)
    for allow in (False, True):
        stages, _ = table1_stages(ctx, [SIM], [TASK], VARIANTS.names(), cores=1, allow_other_recording=allow)
        trains = [s for s in stages if s.kind == "train"]
        assert trains and all(("--allow-other-recording" in s.command(1)) == allow for s in trains)
