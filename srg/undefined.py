"""Statistics that have no value, and how every report says so.

A sweep of one trial has no trial-to-trial variance, so no trial-clustered interval; a bootstrap
needs two trials to resample; a correlation of constant rates and the peak of a flat curve do
not exist. Such a statistic is computed as nan (`srg.stats`), and a report writes it as
`mark(reason)`: a dash and a markdown footnote label. `with_footnotes` then appends, once per
file, the text of each reason the file uses, so a reader sees why, and no report writes "nan",
"inf", or raises, for any number of trials, seeds or exposures.
"""

from __future__ import annotations

import math

ONE_TRIAL = "one-trial"
ONE_TRIAL_BOOTSTRAP = "one-trial-bootstrap"
FEW_POINTS = "few-points"
FLAT_RATES = "flat-rates"
FLAT_CURVE = "flat-curve"

REASONS = {
    ONE_TRIAL: "one trial (scene) behind the number, and one training seed: a trial-clustered interval estimates "
               "the variance between trials, which one trial cannot show; sweep two or more trials (`--trials`)",
    ONE_TRIAL_BOOTSTRAP: "a bootstrap over the trials (scenes), and the trial noise an r is corrected for, need "
                         "two or more trials; sweep more trials (`--trials`)",
    FEW_POINTS: "a correlation needs three points or more (two always correlate ±1)",
    FLAT_RATES: "the rates are the same at every point, or flat within the trials' noise: a correlation of "
                "constant values does not exist",
    FLAT_CURVE: "the curve has the same rate at every exposure: it has no peak",
}


def mark(reason: str) -> str:
    """A statistic that has no value, as every report writes it: a dash and the reason's footnote."""
    if reason not in REASONS:
        raise KeyError(f"no such reason for an undefined statistic: {reason!r} (one of {', '.join(REASONS)})")
    return f"—[^{reason}]"


def is_defined(*values) -> bool:
    """Whether every value is a finite number."""
    return all(v is not None and math.isfinite(v) for v in values)


def with_footnotes(text: str) -> str:
    """`text` (markdown) with the footnotes of the reasons it marks, each once, at its end."""
    used = [key for key in REASONS if f"[^{key}]" in text]
    if not used:
        return text
    notes = "\n".join(f"[^{key}]: Undefined: {REASONS[key]}." for key in used)
    return text.rstrip("\n") + "\n\n" + notes + "\n"


def finite_or_none(obj):
    """`obj` (nested dicts, lists, tuples of numbers) with every nan or ±inf as None: the JSON a
    command prints and the summaries a report returns hold only defined numbers."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    return obj
