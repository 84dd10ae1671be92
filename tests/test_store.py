"""The episodes store: sweeps of different models append to one file at once without losing or
mixing a row; one model is swept by one process at a time; a rewrite keeps others' rows."""

import subprocess
import sys

import pytest

from conftest import blank_row
from srg.store import (EPISODE_FIELDS, StoreError, append_row, drop_model_rows, model_key, model_lock, model_rows,
                       read_rows)

APPEND = """
import sys
from srg.store import EPISODE_FIELDS, append_row
variant, n, path = sys.argv[1], int(sys.argv[2]), sys.argv[3]
for i in range(n):
    append_row(path, {f: "0" for f in EPISODE_FIELDS} | {"split": "test", "task": "pickbig", "sim": "mujoco", "train_sim": "mujoco",
               "variant": variant, "preset": "smoke", "trial": i, "exposure_ms": "100"})
"""


def test_concurrent_appends_of_two_models_keep_every_row(tmp_path):
    path = tmp_path / "episodes.csv"
    procs = [subprocess.Popen([sys.executable, "-c", APPEND, v, "300", str(path)]) for v in ("dp", "full")]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    rows = read_rows(path)
    assert len(rows) == 600 and path.read_text().count("task,sim,") == 1  # one header
    for v in ("dp", "full"):
        mine = model_rows(rows, model_key("pickbig", "mujoco", v, "smoke"))
        assert sorted(int(r["trial"]) for r in mine) == list(range(300))


def test_one_model_is_swept_by_one_process_at_a_time(tmp_path):
    path = tmp_path / "episodes.csv"
    dp, full = model_key("pickbig", "mujoco", "dp", "smoke"), model_key("pickbig", "mujoco", "full", "smoke")
    with model_lock(path, dp):
        with pytest.raises(StoreError, match="another sweep of pickbig_mujoco_mujoco_dp_0_smoke"):
            with model_lock(tmp_path / "." / "episodes.csv", dp):  # the same file by another path
                pass
        with model_lock(path, full):  # another model may write beside it
            pass


def test_dropping_a_model_keeps_the_other_models_rows(tmp_path):
    path = tmp_path / "episodes.csv"
    base = blank_row() | {"task": "pickbig", "sim": "mujoco", "train_sim": "mujoco",
                                              "preset": "smoke", "exposure_ms": "100"}
    for v, trial in (("dp", "0"), ("full", "0"), ("dp", "1")):
        append_row(path, base | {"variant": v, "trial": trial})
    kept = drop_model_rows(path, model_key("pickbig", "mujoco", "dp", "smoke"))
    assert [r["variant"] for r in kept] == ["full"] and [r["variant"] for r in read_rows(path)] == ["full"]


def test_a_first_protocol_file_is_read_as_validation_rows_and_upgraded_by_the_first_append(tmp_path):
    from srg.store import EPISODE_FIELDS_V1, prepare_for_append

    path = tmp_path / "episodes.csv"
    old = {f: "0" for f in EPISODE_FIELDS_V1} | {"task": "pickbig", "sim": "mujoco", "train_sim": "mujoco",
                                                "variant": "dp", "preset": "cpu", "seed": "1000000",
                                                "exposure_ms": "100"}
    path.write_text(",".join(EPISODE_FIELDS_V1) + "\n" + ",".join(old[f] for f in EPISODE_FIELDS_V1) + "\n")
    before = path.read_bytes()
    (row,) = read_rows(path)
    assert (row["split"], row["train_seed"], row["air_closes"], row["device"]) == ("val", "0", "", "cpu")
    assert path.read_bytes() == before  # readers never write
    prepare_for_append(path)
    assert path.read_text().splitlines()[0] == ",".join(EPISODE_FIELDS)
    append_row(path, blank_row() | {"task": "pickbig", "sim": "mujoco", "train_sim": "mujoco", "variant": "dp",
                                    "preset": "cpu", "seed": "2000000"})
    rows = read_rows(path)
    assert [r["split"] for r in rows] == ["val", "test"] and rows[0]["seed"] == "1000000"


def test_a_file_from_before_rows_named_their_device_reads_as_cpu_rows_and_is_upgraded_by_the_first_append(tmp_path):
    from srg.store import EPISODE_FIELDS_V2, prepare_for_append

    path = tmp_path / "episodes.csv"
    old = blank_row() | {"task": "pickbig", "sim": "mujoco", "train_sim": "mujoco", "variant": "dp", "preset": "cpu"}
    path.write_text(",".join(EPISODE_FIELDS_V2) + "\n" + ",".join(old[f] for f in EPISODE_FIELDS_V2) + "\n")
    (row,) = read_rows(path)
    assert row["device"] == "cpu"  # no GPU path existed before the column
    prepare_for_append(path)
    assert path.read_text().splitlines()[0] == ",".join(EPISODE_FIELDS)
    assert read_rows(path) == [row]
