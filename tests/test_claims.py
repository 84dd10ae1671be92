"""The claim checks of srg/claims.py on hand-built tables: each verdict where the numbers
leave no doubt, and differences centred on the table's own AVG."""

import pytest

from srg.claims import CLAIMS
from srg.exposures import EXPOSURES_MS
from srg.report.table import Table


def rows(variant, successes_at, trials=20, attempts_at=None):
    """`trials` episodes per exposure; successes_at(t) of them succeed, each with one grasp
    attempt that succeeds, unless attempts_at(t, succeeded) gives an episode's (attempts, grasp
    successes)."""
    out = []
    for t in EXPOSURES_MS:
        for i in range(trials):
            ok = i < successes_at(t)
            attempts, grasped = attempts_at(t, ok) if attempts_at else (1, int(ok))
            out.append({"task": "pickbig", "target": "", "sim": "mujoco", "train_sim": "mujoco", "variant": variant,
                        "train_seed": 0, "preset": "cpu", "split": "test", "air_closes": 0, "exposure_ms": f"{t:g}", "trial": i, "tsr": int(ok),
                        "grasp_attempts": attempts, "grasp_successes": grasped,
                        "end_reason": "success" if ok else "time_limit"})
    return out


def verdict(table, number):
    return CLAIMS[number - 1].check(table)


def test_full_best_holds_when_it_wins_everywhere_and_fails_when_it_loses():
    table = Table(rows("full", lambda t: 20) + rows("dp", lambda t: 2), "cpu", "mujoco")
    assert verdict(table, 1)[0] == "holds"
    table = Table(rows("full", lambda t: 2) + rows("dp", lambda t: 20), "cpu", "mujoco")
    assert verdict(table, 1)[0] == "fails"
    table = Table(rows("full", lambda t: 10) + rows("dp", lambda t: 10), "cpu", "mujoco")
    assert verdict(table, 1)[0] == "inconclusive"


def test_dp_collapse_at_extremes():
    collapsed = Table(rows("dp", lambda t: 0 if t in (10, 170) else 18), "cpu", "mujoco")
    assert verdict(collapsed, 6)[0] == "holds"
    flat = Table(rows("dp", lambda t: 18), "cpu", "mujoco")
    assert verdict(flat, 6)[0] == "fails"


def test_missing_variant_and_task_are_not_evaluated():
    table = Table(rows("dp", lambda t: 10), "cpu", "mujoco")
    assert verdict(table, 3)[0] == "not evaluated"  # no +Depth
    assert verdict(table, 4)[0] == "not evaluated"  # no PickCup


def test_avg_gsr_difference_is_the_tables_difference_inside_its_interval():
    # Every episode succeeds; the full model grasps once, DP needs 1 + (t // 40) attempts with one
    # success: attempts differ across exposures, so the AVG (a mean of rates) is not pooled GSR.
    full = Table(rows("full", lambda t: 20) + rows("dp", lambda t: 20, attempts_at=lambda t, ok: (1 + t // 40, 1)),
                 "cpu", "mujoco")
    a, b = full.get("pickbig", "full", "GSR", "AVG"), full.get("pickbig", "dp", "GSR", "AVG")
    assert b.rate != pytest.approx(b.k / b.n)
    assert verdict(full, 5)[0] == "not evaluated"  # claim 5 is GraspPrompt against DP: no GraspPrompt here
    verdict_2, text = verdict(full, 2)  # the full model's AVG GSR is the highest
    assert verdict_2 == "holds"
    assert f"Δ {100 * (a.rate - b.rate):+.0f}" in text
    lo, hi = b.interval
    assert lo <= b.rate <= hi


def test_claims_markdown_names_tasks_and_models_as_table1_does_and_each_tasks_seeds():
    from srg.report.render import claims_markdown

    pickbig = rows("full", lambda t: 20) + rows("dp", lambda t: 2)
    pickcup = [{**r, "task": "pickcup"} for r in pickbig]
    text = claims_markdown(Table(pickbig + pickcup, "cpu", "mujoco"), CLAIMS[:1])
    line = next(x for x in text.splitlines() if x.startswith("| 1 |"))
    assert "PickBig: Ours 100 vs DP 10" in line and "PickCup: Ours 100 vs DP 10" in line
    assert line.endswith("| PickBig: DP 1, Ours 1; PickCup: DP 1, Ours 1 | one |")  # one demo recording


def test_a_claim_over_every_task_is_not_evaluated_while_a_task_lacks_the_model_and_fails_on_one_counterexample():
    pickbig = rows("full", lambda t: 20) + rows("dp", lambda t: 2)
    pickcup_dp_only = [{**r, "task": "pickcup"} for r in rows("dp", lambda t: 2)]
    partial = Table(pickbig + pickcup_dp_only, "cpu", "mujoco")
    assert verdict(Table(pickbig, "cpu", "mujoco"), 1)[0] == "holds"
    for number in (1, 2, 7):  # highest AVG TSR, highest AVG GSR, beats DP at the extremes: "in every task"
        found, numbers = verdict(partial, number)
        assert found == "not evaluated", (number, numbers)
        assert "PickCup: no complete" in numbers and "PickBig: Ours 100 vs DP 10" in numbers
    pickcup_lost = [{**r, "task": "pickcup"} for r in rows("full", lambda t: 2) + rows("dp", lambda t: 20)]
    assert verdict(Table(pickbig + pickcup_lost, "cpu", "mujoco"), 1)[0] == "fails"
    pickgoods_lost = [{**r, "task": "pickgoods"} for r in pickcup_lost]
    mixed = Table(pickbig + pickcup_dp_only + pickgoods_lost, "cpu", "mujoco")
    assert verdict(mixed, 1)[0] == "fails"  # a counterexample outweighs a task not evaluated
