"""Writing a file so that a reader never sees half of it: everything the harness writes whole
(checkpoints, tables, JSON, episode files, plots) goes to a temporary file beside the target,
is flushed to disk, and is renamed over the target in one step. A run killed mid-write leaves
the old file (or none) and a temporary file that the next write replaces. `read_csv` is the
reading side for the small CSV files the harness writes whole; `save_figure` writes a plot."""

from __future__ import annotations

import csv
import json
import os
import secrets
from contextlib import contextmanager
from pathlib import Path


def temporary_path(path: Path) -> Path:
    """Where `path` is written before the rename: hidden, beside it, unique to this writer (two
    writers of one file never share one), keeping its suffix (some writers, matplotlib's among
    them, pick the format from the suffix)."""
    path = Path(path)
    return path.with_name(f".{path.stem}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Delete the temporary files of `path` left by writers that were killed mid-write (their
    process is gone); returns them."""
    path = Path(path)
    removed = []
    for tmp in path.parent.glob(f".{path.stem}.*.tmp{path.suffix}"):
        pid = tmp.name[len(path.stem) + 2:].split("-", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextmanager
def naming(path: Path):
    """Within the block, an OSError that names no file (a write that found no space, a flush on
    a read-only mount) names `path`, as open's own errors do: its message is what a user sees."""
    try:
        yield
    except OSError as e:
        if e.filename is None and e.errno is not None:
            raise type(e)(e.errno, e.strerror, str(path)) from e
        raise


@contextmanager
def atomic_path(path: Path):
    """Yields the temporary path to write to; renames it over `path` when the block succeeds
    and removes it when the block raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path)
    tmp = temporary_path(path)
    try:
        with naming(path):
            yield tmp
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
            os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextmanager
def atomic_open(path: Path, mode: str = "w", **kwargs):
    """`open` for writing a whole file atomically (mode "w" or "wb")."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes whole files (mode 'w' or 'wb'), got {mode!r}")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as f:
        yield f


def write_text_atomic(path: Path, text: str) -> None:
    with atomic_open(path) as f:
        f.write(text)


def write_json_atomic(path: Path, obj) -> None:
    write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")


def read_csv(path: Path) -> list[dict]:
    """A CSV file's rows as dicts; no rows when the file is not there (yet)."""
    if not Path(path).exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def save_figure(fig, path: Path, title: str, caption: str = "", dpi: int = 110, legend=None) -> None:
    """Title a matplotlib figure at its top left, with `legend` ((handles, labels), for the whole
    figure) on its own line under the title and `caption` (what its marks mean) under the
    figure, each given the room its lines take at this figure's width, and write it whole to
    `path`."""
    import math
    import textwrap

    import matplotlib.pyplot as plt

    width, height = fig.get_size_inches()
    title_lines = textwrap.wrap(title, max(20, int(width * 72 / (11 * 0.55))))
    top = 0.14 + 0.2 * len(title_lines)  # inches
    # a text, not a suptitle: tight_layout would make room for a suptitle a second time
    fig.text(0.01, 1 - 0.06 / height, "\n".join(title_lines), ha="left", va="top", fontsize=11)
    if legend is not None:
        handles, labels = legend
        ncol = max(1, min(len(labels), int(width // 1.7)))
        fig.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.005, 1 - top / height), ncol=ncol,
                   fontsize=8, frameon=False)
        top += 0.2 * math.ceil(len(labels) / ncol) + 0.06
    bottom = 0.0
    if caption:
        # about 0.55 em a character in the default sans-serif font
        lines = textwrap.wrap(caption, max(20, int(width * 72 / (7.5 * 0.55))))
        fig.text(0.01, 0.04 / height, "\n".join(lines), fontsize=7.5, va="bottom")
        bottom = 0.1 + len(lines) * 7.5 * 1.3 / 72
    fig.tight_layout(rect=(0, bottom / height, 1, 1 - top / height))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
