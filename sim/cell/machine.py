"""The machine a simulated cell's physics runs on: the CPU and its vector instruction sets, and the builds whose
floating-point results depend on them (MuJoCo; numpy's SIMD dispatch, which uses other sin/cos/arccos kernels on
AVX-512; OpenBLAS's kernel). A closed-loop pick amplifies differences in the last bit into other contacts, so each
trial outcome is recorded with these facts (docs/sim-cell.md, "Reproducibility").
"""

from __future__ import annotations

import functools
import platform
from pathlib import Path

# The vector extensions that change which kernels numpy, OpenBLAS and libm pick (x86-64, then Arm).
VECTOR_FLAGS = ("avx512f", "avx512dq", "avx512vl", "avx2", "fma", "avx", "sse4_2", "asimd", "sve")


CPU_ID_KEYS = ("vendor_id", "cpu family", "model", "stepping")  # what tells two CPUs of one marketing name apart


def _cpuinfo() -> tuple[str, str, set]:
    """(model name, vendor/family/model/stepping, flags) of the first CPU in /proc/cpuinfo; the platform's
    processor name, no id and no flags where it is absent."""
    model, ids, flags = platform.processor() or platform.machine(), {}, set()
    try:
        text = Path("/proc/cpuinfo").read_text(errors="replace")
    except OSError:
        return model, "", flags
    for line in text.split("\n\n")[0].splitlines():
        key, _, value = line.partition(":")
        key, value = key.strip(), value.strip()
        if key in ("model name", "Model") and value:
            model = value
        elif key in CPU_ID_KEYS:
            ids[key] = value
        elif key in ("flags", "Features"):
            flags = set(value.split())
    return model, " ".join(f"{key} {ids[key]}" for key in CPU_ID_KEYS if key in ids), flags


def _numpy_dispatch() -> list[str]:
    """The SIMD targets numpy found on this CPU beyond its baseline (its own runtime report)."""
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    except ImportError:
        return []
    return [name for name in __cpu_dispatch__ if __cpu_features__.get(name) and name not in __cpu_baseline__]


def _blas_kernels() -> list[str]:
    """Each loaded BLAS library with its kernel family ('libscipy_openblas64_-32a4b2a6.so Haswell', SkylakeX,
    Zen, ...): numpy, scipy and other wheels each load their own, with its own choice."""
    from threadpoolctl import threadpool_info

    return sorted({f"{Path(info.get('filepath', '')).name} {info.get('architecture')}" for info in threadpool_info()
                   if info.get("user_api") == "blas"})


@functools.lru_cache(maxsize=1)
def machine_facts() -> dict:
    """CPU model and id, machine type, the vector extensions of VECTOR_FLAGS it has, numpy's dispatched SIMD targets,
    the BLAS kernels, and the MuJoCo, numpy and Python versions (JSON-ready)."""
    import mujoco
    import numpy

    model, cpu_id, flags = _cpuinfo()
    return {"cpu_model": model, "cpu_id": cpu_id, "machine": platform.machine(),
            "vector_extensions": [flag for flag in VECTOR_FLAGS if flag in flags],
            "numpy_simd": _numpy_dispatch(), "blas_kernels": _blas_kernels(), "mujoco": mujoco.__version__,
            "numpy": numpy.__version__, "python": platform.python_version()}
