"""Validation and test seeds: disjoint from each other and from the demos; a sweep's rows say
their split; and no episodes file committed to this repository holds a test seed in a row that
is not a test row (the test range was new when the split was made: nothing was tuned on it)."""

import subprocess

import pytest

from srg.context import MAX_TRIALS, SPLIT_SEED_BASE, EvalError, trial_seed
from srg.context import RunContext
from srg.eval import sweep
from srg.layout import SOURCE_ROOT, Layout
from srg.presets import PRESETS
from srg.store import read_rows


def split_of_seed(seed: int) -> str | None:
    for split, base in SPLIT_SEED_BASE.items():
        if base <= seed < base + MAX_TRIALS:
            return split
    return None


def test_the_ranges_are_disjoint_and_far_from_the_demos():
    ranges = sorted((base, base + MAX_TRIALS) for base in SPLIT_SEED_BASE.values())
    assert all(a[1] <= b[0] for a, b in zip(ranges, ranges[1:]))
    largest_demo_set = max(p.data.demos_per_task for p in map(PRESETS.get, PRESETS.names()))
    assert ranges[0][0] > 100 * largest_demo_set  # demo seeds count up from 0
    assert trial_seed(0, "val") != trial_seed(0, "test")
    with pytest.raises(EvalError, match="--split"):
        trial_seed(0, "train")
    with pytest.raises(EvalError, match="outside"):
        trial_seed(MAX_TRIALS, "test")


def test_val_and_test_sweeps_write_rows_with_disjoint_seeds(smoke_models, tmp_path):
    layout = Layout("smoke", smoke_models)
    out = tmp_path / "episodes.csv"
    for split in ("val", "test"):
        sweep("pickbig", "mujoco", "dp", RunContext.of(PRESETS.get("smoke"), layout.root, split=split),
              exposures=[100], trials=2, workers=1, out=out, progress=False)
    rows = read_rows(out)
    seeds = {split: {int(r["seed"]) for r in rows if r["split"] == split} for split in ("val", "test")}
    assert len(rows) == 4 and all(len(s) == 2 for s in seeds.values())
    assert not seeds["val"] & seeds["test"]
    assert all(split_of_seed(s) == split for split, found in seeds.items() for s in found)


def committed_episode_files() -> list:
    listed = subprocess.run(["git", "ls-files", "*episodes*.csv"], cwd=SOURCE_ROOT, capture_output=True, text=True,
                            check=True).stdout.split()
    return [SOURCE_ROOT / p for p in listed]


def test_no_committed_row_outside_the_test_split_holds_a_test_seed():
    files = committed_episode_files()
    assert files, "the repository's committed sweeps were not found"
    for path in files:
        for r in read_rows(path, registered=False):  # probes' rows of variant files not kept included
            # a first-protocol row is read as val: it was made on what is now the validation range
            assert split_of_seed(int(r["seed"])) == r["split"], (path, r["variant"], r["seed"], r["split"])


def test_another_models_rows_of_one_split_do_not_block_the_other(smoke_models, tmp_path):
    """First-protocol validation rows from an older model stay; the test sweep of today's model
    runs beside them, and --fresh on a split replaces that split's rows alone."""
    from conftest import blank_row

    from srg.store import append_row

    layout, out = Layout("smoke", smoke_models), tmp_path / "episodes.csv"
    old = blank_row(task="pickbig", sim="mujoco", train_sim="mujoco", variant="dp", preset="smoke", split="val",
                    seed="1000000", exposure_ms="100", checkpoint="an-older-model")
    append_row(out, old)
    smoke = PRESETS.get("smoke")
    sweep("pickbig", "mujoco", "dp", RunContext.of(smoke, layout.root, split="test"), exposures=[100], trials=1,
          workers=1, out=out, progress=False)
    with pytest.raises(EvalError, match="--fresh"):
        sweep("pickbig", "mujoco", "dp", RunContext.of(smoke, layout.root, split="val"), exposures=[100], trials=1,
              workers=1, out=out, progress=False)
    sweep("pickbig", "mujoco", "dp", RunContext.of(smoke, layout.root, split="val"), exposures=[100], trials=1,
          workers=1, out=out, progress=False, fresh=True)
    rows = read_rows(out)
    assert sorted(r["split"] for r in rows) == ["test", "val"]
    assert len({r["checkpoint"] for r in rows}) == 1 and rows[0]["checkpoint"] != "an-older-model"
