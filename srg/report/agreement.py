"""How far two sets of rates agree, as the reports write it: a curve's Pearson r with another
(observed and corrected for the trials' noise, `srg.stats.pearson_agreement`), its peak exposures
with the bootstrap's support, and the texts that say what those numbers mean. The paper
comparison and the cross-simulator report both use these.
"""

from __future__ import annotations

import numpy as np

from srg.exposures import EXPOSURES_MS
from srg.stats import peak_support, pearson_agreement
from srg.undefined import FEW_POINTS, FLAT_CURVE, FLAT_RATES, ONE_TRIAL_BOOTSTRAP, is_defined, mark


def curve_agreement(rates, other) -> dict:
    """Pearson r between a model's exposure curve and another's, observed and corrected for the
    trials' noise with its 95% bootstrap interval over the trials (`srg.stats.pearson_agreement`):
    `rates` is (exposures, trials) of per-trial outcomes; `other` is a fixed curve (the paper's)
    or a matrix of the same trials (the same model or task in another simulator, its columns
    resampled with the same indices: the scenes are paired)."""
    return pearson_agreement(np.asarray(rates, float), np.asarray(other, float))


def peaks(curve) -> list[float]:
    """The exposures at a curve's maximum (all of them when several tie)."""
    curve = np.round(np.asarray(curve, float), 9)
    return [float(e) for e, r in zip(EXPOSURES_MS, curve) if r == curve.max()]


def measured_peaks(rates) -> dict:
    """The exposures a measured curve (exposures x trials) peaks at, and the share of bootstrap
    resamples of its trials that peak there too (`srg.stats.peak_support`); a flat curve has no
    peak, and one trial no share (`undefined` says why)."""
    at = peaks(np.asarray(rates, float).mean(1))
    if len(at) == len(EXPOSURES_MS):
        return {"ms": [], "support": float("nan"), "undefined": FLAT_CURVE}
    support = peak_support(rates, [EXPOSURES_MS.index(e) for e in at])
    return {"ms": at, "support": round(support, 3), "undefined": None if is_defined(support) else ONE_TRIAL_BOOTSTRAP}


PEAK_TEXT = ("A measured peak's share (in brackets): of the bootstrap's resamples of the trials, those whose curve "
             "peaks there too; with a low share, the trials' noise could as well have put the peak at another "
             "exposure.")


# What the reports say of every r they give (`srg.stats.pearson_agreement`).
R_CORRECTED_TEXT = (
    "Each r corrected for the trials' noise, which pulls an observed r toward 0 however alike the true "
    "rates are (Spearman's correction for attenuation: the spreads and the covariance less the part the "
    "trials alone contribute), with a 95% percentile bootstrap interval over the trials (scenes); the "
    "observed r beside it. The interval can lie below the corrected r: a resample's own truth is the "
    "observed, noisy set of rates; how often it covers the true r on synthetic sweeps is measured by "
    "`python repro/probes/r_coverage.py` (results/checks/r_coverage.json). A marked \"—\": no r, for the reason its "
    "footnote gives. \"*\": the correction came out past ±1, as it can where the rates spread little beyond "
    "the trials' noise, and is shown at the bound: read its interval, not the point.")
MMRV_TEXT = (
    "MMRV is as observed, its interval the same bootstrap's: the trials' noise flips models whose rates are "
    "close, so MMRV errs upward, and its interval covers less than it claims where the true order agrees "
    "(results/checks/r_coverage.json, rankings).")


def r_cells(x: dict) -> str:
    """Two table cells: the corrected r with its interval (starred where it was clipped at ±1),
    and the observed r; each undefined one marked with its reason."""
    observed_why = FEW_POINTS if x.get("undefined") == FEW_POINTS else FLAT_RATES
    observed = mark(observed_why) if not is_defined(x["pearson_r"]) else f"{x['pearson_r']:.2f}"
    corrected = with_interval(x["pearson_r_corrected"], x["pearson_r_corrected_ci"],
                              why=x.get("undefined") or FLAT_RATES)
    star = "*" if x["pearson_r_corrected_clipped"] else ""
    return f"{corrected.replace(' [', star + ' [', 1)} | {observed}"


def with_interval(value: float, interval, digits: int = 2, why: str = ONE_TRIAL_BOOTSTRAP) -> str:
    """A statistic and its interval, each undefined part (nan) marked with `why`."""
    if not is_defined(value):
        return mark(why)
    if not is_defined(*interval):
        return f"{value:.{digits}f} [{mark(why)}]"
    return f"{value:.{digits}f} [{interval[0]:.{digits}f}, {interval[1]:.{digits}f}]"


def peaks_text(peaks_by: dict, order) -> str:
    """Each curve's peak exposures, a measured one's with its share (`measured_peaks`)."""
    def one(p) -> str:
        if isinstance(p, dict) and p.get("undefined") == FLAT_CURVE:
            return mark(FLAT_CURVE)
        if isinstance(p, dict):
            support = f"{p['support']:.0%}" if is_defined(p["support"]) else mark(p["undefined"])
            return f"{', '.join(f'{e:g}' for e in p['ms'])} ({support})"
        return ", ".join(f"{e:g}" for e in p)
    return " / ".join(one(peaks_by[k]) for k in order)
