"""The files of a study run under ``DIR/data`` (the registry :mod:`quadlab.report.files`):
which file holds what, written through the one I/O edge (:mod:`quadlab.io_edge`), and the
removal of an earlier run's files."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from quadlab import io_edge
from quadlab.report.files import DATA_DIR, REPORT_NAME, data_globs

if TYPE_CHECKING:  # pragma: no cover - pandas is imported where a table is made (not in the
    import pandas as pd  # pool's workers, which import this module with the study's units)

    from quadlab.studies.study import StudyValues

#: The Bode unit's id, which names its data file (``quadlab.studies.study.BODE_UNIT``).
BODE_UNIT = "bode-lqr-cascade"

__all__ = [
    "DATA_PATTERNS",
    "clear_stale",
    "data_files",
    "estimates_frame",
    "write_data",
]


def _write_frame(frame: pd.DataFrame, path: Path, metadata: Mapping | None = None) -> Path:
    """A table as Parquet (``metadata`` as JSON under ``quadlab.study`` in the schema) or CSV,
    written atomically by the I/O edge."""
    if path.suffix == ".csv":
        return io_edge.write_atomic(path, frame.to_csv(index=False))
    return io_edge.write_parquet(
        frame, path, None if metadata is None else {"quadlab.study": metadata}
    )


#: Files a run writes in ``DATA_DIR`` (globs of the registry), removed when a run is incomplete.
DATA_PATTERNS = data_globs()


def data_files(
    sv: StudyValues, tables: Mapping[str, pd.DataFrame]
) -> dict[str, Callable[[Path], Path]]:
    """Every file of ``DATA_DIR`` by name, with the function that writes it to a path (every
    name is one of :data:`quadlab.report.files.DATA_FILES`, which ``docs/study.md`` lists)."""

    def sim(res) -> Callable[[Path], Path]:
        return lambda path: io_edge.save_result(res, path)

    def frame(df: pd.DataFrame, meta: Mapping | None = None) -> Callable[[Path], Path]:
        return lambda path: _write_frame(df, path, meta)

    def text(content: str) -> Callable[[Path], Path]:
        return lambda path: io_edge.write_atomic(path, content)

    files: dict[str, Callable[[Path], Path]] = {}
    for a, study in sv.steps.items():
        for sub, res in study.runs.items():
            files[f"step-{a}-{sub}.parquet"] = sim(res)
    for a, rob in sv.robustness.items():
        files[f"robustness-{a}.parquet"] = sim(rob.result)
    for a, tr in sv.tracks.items():
        files[f"track-{a}.parquet"] = sim(tr.result)
        meta = {"architecture": a, "seed": tr.seed, "attitude_filter": tr.attitude_filter}
        files[f"track-{a}-estimates.parquet"] = frame(estimates_frame(tr), meta)
    files[f"{BODE_UNIT}.parquet"] = frame(sv.bode.to_frame(), sv.bode.to_dict())
    for key, tune in sv.tunes.items():
        files[f"tuned-{key.replace('/', '-')}.toml"] = text(tune.toml)
    for name, df in tables.items():
        files[f"{name}.csv"] = frame(df)
    return files


def write_data(
    files: Mapping[str, Callable[[Path], Path]],
    data: Path,
    *,
    between: Callable[[], None] | None = None,
) -> list[Path]:
    """Write every file, then remove the files of an earlier run that this one did not write.

    ``between`` is called after each file (``quadlab study`` keeps its figure pool fed there).
    """
    written = []
    for name, write in files.items():
        written.append(write(data / name))
        if between is not None:
            between()
    keep = set(written)
    for pattern in DATA_PATTERNS:
        for p in data.glob(pattern):
            if p not in keep:
                p.unlink(missing_ok=True)
    return written


def estimates_frame(track) -> pd.DataFrame:
    """The tracking run's estimates (:attr:`TrackStudy.estimates`) as a table, one row per
    sample: ``t_s``, the estimated state ``est_<state>_<unit>``, the estimated and true inertial
    acceleration (m/s²) and the estimated jerk (m/s³) where the architecture runs the jerk
    filter."""
    import pandas as pd

    from quadlab.sim.result import STATE_COLUMNS

    est = track.estimates
    cols: dict[str, np.ndarray] = {"t_s": np.asarray(est.time, dtype=float)}
    x_hat = np.asarray(est.x_hat, dtype=float)
    for j, name in enumerate(STATE_COLUMNS):
        cols[f"est_{name}"] = x_hat[:, j]
    for key, prefix, unit in (
        ("acc_hat", "est_a", "m_s2"),
        ("jerk_hat", "est_j", "m_s3"),
        ("acc_true", "true_a", "m_s2"),
    ):
        if getattr(est, key) is not None:
            arr = np.asarray(getattr(est, key), dtype=float)
            for j, axis in enumerate("xyz"):
                cols[f"{prefix}{axis}_{unit}"] = arr[:, j]
    return pd.DataFrame(cols)


def clear_stale(out: Path) -> None:
    """Remove the report and data files of an earlier run (before an incomplete run reports)."""
    (out / REPORT_NAME).unlink(missing_ok=True)
    data = out / DATA_DIR
    if data.is_dir():
        for pattern in DATA_PATTERNS:
            for p in data.glob(pattern):
                p.unlink(missing_ok=True)
