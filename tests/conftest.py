import os
import shutil

import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_sessionstart(session):
    # CI sets QUADLAB_REQUIRE_BROWSER=1 after installing chromium: the report's browser checks
    # must then run rather than skip.
    if os.environ.get("QUADLAB_REQUIRE_BROWSER") == "1" and shutil.which("chromium") is None:
        raise pytest.UsageError("QUADLAB_REQUIRE_BROWSER=1 but `chromium` is not on PATH")
