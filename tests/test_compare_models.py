"""repro/compare_models.py: two models' rates on their shared trials, the paired difference and
McNemar's test, per target object where a task asks for several."""

import pytest

from conftest import blank_row, load_repro_script


def _rows(preset, successes, cups=("mug", "green_mug")):
    return [blank_row(task="pickcup", sim="mujoco", train_sim="mujoco", variant="dp", preset=preset, split="val",
                      exposure_ms="100", trial=str(i), target=cups[i % 2], tsr=str(int(ok)),
                      grasp_attempts="1", grasp_successes=str(int(ok)), end_reason="success" if ok else "time_limit")
            for i, ok in enumerate(successes)]


def test_the_comparison_is_paired_on_the_shared_trials():
    compare = load_repro_script("compare_models").compare
    a = _rows("cpu", [1, 1, 1, 1, 0, 1, 1, 1, 1, 1])
    b = _rows("cpu-multitask", [1, 0, 1, 0, 0, 1, 0, 1, 1, 1] + [1])  # an 11th trial only b has
    out = compare(a, b)
    assert out["cells"] == 10 and out["a"]["tsr"] == 0.9 and out["b"]["tsr"] == 0.6
    assert out["successes_only_under"] == {"a": 3, "b": 0}
    assert out["mcnemar_exact_p"] == pytest.approx(0.25)  # 3 of 3 discordant trials: 2 x 0.5^3
    d, (lo, hi) = out["tsr_difference_a_minus_b"]["value"], out["tsr_difference_a_minus_b"]["interval95"]
    assert d == pytest.approx(0.3) and lo < 0.3 < hi
    lo_a, hi_a = out["a"]["tsr_wilson95"]
    assert lo_a < 0.9 < hi_a
    assert out["a"]["tsr_by_target"] == {"green_mug": 1.0, "mug": 0.8}  # trial 4 (a mug) failed
    with pytest.raises(SystemExit, match="share no"):
        compare(a, [])
