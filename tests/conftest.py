import os
import shutil
import sys

import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


def _pin_openblas_kernels() -> None:
    """Run OpenBLAS's SkylakeX kernels wherever the CPU has them (docs/simulation.md, "Last bits").

    The regression and golden data were computed with those kernels. OpenBLAS picks its kernels
    by CPU model (or by ``OPENBLAS_CORETYPE``, which some machines set: ``Haswell`` on an AMD
    EPYC here), and another kernel sums a matrix product in another order: the designs then
    differ in the last bit, and the chaotic robustness cells (and the order LAPACK returns two
    close eigenvalues in) amplify that into different numbers. Pinning the kernels, overriding
    the environment, keeps these tests about the code, not about the CPU. Must run before NumPy
    loads OpenBLAS.
    """
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            flags = next((ln.split(":", 1)[1].split() for ln in f if ln.startswith("flags")), [])
    except OSError:
        return
    if {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"} <= set(flags):
        os.environ["OPENBLAS_CORETYPE"] = "SkylakeX"


assert "numpy" not in sys.modules, "conftest must set the BLAS kernels before NumPy is imported"
_pin_openblas_kernels()


def pytest_sessionstart(session):
    # CI sets QUADLAB_REQUIRE_BROWSER=1 after installing chromium: the report's browser checks
    # must then run rather than skip.
    if os.environ.get("QUADLAB_REQUIRE_BROWSER") == "1" and shutil.which("chromium") is None:
        raise pytest.UsageError("QUADLAB_REQUIRE_BROWSER=1 but `chromium` is not on PATH")
