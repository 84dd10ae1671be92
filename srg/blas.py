"""numpy's BLAS kernels, pinned so that what srg records does not depend on the machine's CPU.

numpy's OpenBLAS chooses its kernels from the CPU when it loads: SkylakeX's on an AVX-512 CPU,
Haswell's on an AVX2 one. Their sums round differently in the last bits, and the expert's
inverse kinematics (a small linear solve every control step) carries that into a recorded demo's
trajectory. One commit recorded other demos on an AVX2 machine than on AVX-512 ones, and an
AVX-512 machine given Haswell's kernels recorded the AVX2 machine's demos exactly
(results/checks/demo_dispatch_avx512.json). So srg takes Haswell's kernels wherever the CPU can
run them, and every result's provenance names the kernels it ran with.

OpenBLAS reads the choice once, as it loads, so `import srg` makes it (before numpy is imported,
in `srg` commands and in anything that imports srg first) and worker processes inherit it. Your
own OPENBLAS_CORETYPE wins; set it empty for the CPU's own kernels.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Mapping, MutableMapping
from pathlib import Path

CORETYPE_ENV = "OPENBLAS_CORETYPE"
PINNED_CORETYPE = "Haswell"
# what OpenBLAS's Haswell kernels execute: a CPU without both would stop at the first one
HASWELL_FLAGS = frozenset({"avx2", "fma"})
CPUINFO = Path("/proc/cpuinfo")
# the variable as this process started, before pin_kernels: a user's choice, a parent's, or None
STARTED_WITH = os.environ.get(CORETYPE_ENV)


def cpu_flags(cpuinfo: Path = CPUINFO) -> frozenset[str]:
    """The x86 feature flags of the first CPU in /proc/cpuinfo; none where there is no such file
    or line (another OS, another architecture)."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "flags":
            return frozenset(value.split())
    return frozenset()


def pin_kernels(environ: MutableMapping[str, str] = os.environ, flags: frozenset[str] | None = None,
                numpy_loaded: bool | None = None) -> str | None:
    """Sets OPENBLAS_CORETYPE where it is unset: to Haswell's kernels where the CPU can run them,
    or, in a process that loaded numpy before srg (too late to choose its kernels), to the kernels
    it runs, so that the workers it starts compute as it does. Returns the value it is left at
    (None: unset, so OpenBLAS chooses from the CPU)."""
    if CORETYPE_ENV in environ:
        return environ[CORETYPE_ENV]
    if "numpy" in sys.modules if numpy_loaded is None else numpy_loaded:
        running = [lib["architecture"] for lib in loaded_kernels() if lib["internal_api"] == "openblas"]
        if running and running[0]:
            environ[CORETYPE_ENV] = running[0]
    elif HASWELL_FLAGS <= (cpu_flags() if flags is None else flags):
        environ[CORETYPE_ENV] = PINNED_CORETYPE
    return environ.get(CORETYPE_ENV)


def environment_for_other_code(environ: Mapping[str, str] = os.environ) -> dict[str, str]:
    """This process's environment for a child that runs another checkout's srg: without the
    kernels srg chose here, which that checkout chooses for itself (or, being older, leaves to
    the CPU), but with the user's own choice."""
    out = {k: v for k, v in environ.items() if k != CORETYPE_ENV}
    if STARTED_WITH is not None:
        out[CORETYPE_ENV] = STARTED_WITH
    return out


def loaded_kernels() -> list[dict]:
    """The BLAS libraries this process has loaded (numpy's, once numpy is imported; any others a
    package brought), each with the kernels it runs ("architecture") and its version."""
    from threadpoolctl import threadpool_info

    return [{k: info.get(k) for k in ("internal_api", "version", "architecture")}
            for info in threadpool_info() if info.get("user_api") == "blas"]


def kernels_provenance() -> dict:
    """What a result records of its BLAS: the variable as the process saw it and the kernels
    numpy's BLAS took (imports numpy, which every result's code has loaded already)."""
    importlib.import_module("numpy")  # loads its BLAS, so that threadpoolctl finds it
    return {CORETYPE_ENV: os.environ.get(CORETYPE_ENV), "libraries": loaded_kernels()}
