"""Camera exposures: the paper's ten, and the one way every reader and writer checks, keys and
prints an exposure.

An exposure is milliseconds in (0, MAX_EXPOSURE_MS]. A sweep's cell, an episode row and a
recording's name all hold it in its canonical form (`canonical_exposure`: to the microsecond), so 100 and
100.0000001 are one cell and the value written is the value compared; `exposure_text` is how a file
writes it (`100`, `12.5`). `parse_exposures` reads a command line's `--exposures 10,100`; `check_exposure` is the
check itself, for a value from anywhere (the environment's reset options, `srg viz --episode`).
The AVG of a table is not an exposure: it is the report's column, never passed where one goes.
"""

from __future__ import annotations

import math

EXPOSURES_MS = (10, 20, 40, 60, 80, 100, 120, 140, 160, 170)  # Table 1's columns
NOMINAL_EXPOSURE_MS = 100.0  # the demonstrations' and the noise-free renders' exposure
MAX_EXPOSURE_MS = 1000.0


class ExposureError(ValueError):
    pass


def check_exposure(exposure_ms) -> float:
    """The exposure as a float, or an error naming the value and the range."""
    try:
        t = float(exposure_ms)
    except (TypeError, ValueError):
        raise ExposureError(f"an exposure is a number of milliseconds, got {exposure_ms!r}") from None
    if not math.isfinite(t) or not 0.0 < t <= MAX_EXPOSURE_MS:
        raise ExposureError(f"exposure must be in (0, {MAX_EXPOSURE_MS:g}] ms, got {exposure_ms!r}")
    return t


def canonical_exposure(exposure_ms) -> float:
    """A checked exposure as a cell's key: milliseconds to the microsecond."""
    return round(check_exposure(exposure_ms), 3)


def exposure_text(exposure_ms) -> str:
    """A checked exposure as the files write it: `100`, `12.5`, never `100.0`."""
    return f"{canonical_exposure(exposure_ms):.3f}".rstrip("0").rstrip(".")


def canonical_exposures(values) -> list[float]:
    """Each exposure checked and canonical, each once, in the order given: repeated or near-equal
    values are one cell."""
    return list(dict.fromkeys(canonical_exposure(v) for v in values))


def parse_exposures(option: str | None) -> list[float]:
    """`--exposures 10,100,170` as canonical exposures; all ten where it is empty."""
    if not option:
        return list(EXPOSURES_MS)
    try:
        values = [float(v) for v in option.split(",") if v.strip()]
    except ValueError:
        raise ExposureError(f"--exposures takes comma-separated milliseconds (e.g. 10,100,170), got {option!r}") from None
    if not values:  # "," or " ": asked for some exposures and named none
        raise ExposureError(f"--exposures names no exposure in {option!r}; leave it out for all ten")
    return canonical_exposures(values)
