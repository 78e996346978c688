"""Bad command-line input: one line on stderr naming the option, exit code 2, nothing computed
first, no traceback (issue 13, items 3–5; docs/cli.md).

"Nothing computed first" is checked by replacing every function a command computes with (the
studies, the designs, the benchmark) by one that fails the test if it is called.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest
from typer.testing import CliRunner

from quadlab import __version__
from quadlab import _cli_util as io
from quadlab.cli import app
from quadlab.constants import ARCHITECTURES, TUNABLE_SUBSYSTEMS

runner = CliRunner()

# Every function a command computes with, by module.
_COMPUTE = {
    "quadlab.studies.step": ("run_step_study",),
    "quadlab.studies.robustness": ("run_robustness",),
    "quadlab.studies.track": ("run_track",),
    "quadlab.studies.tune": ("run_tune",),
    "quadlab.studies.study": ("run_study",),
    "quadlab.bench": ("bench_architecture",),
    "quadlab.control.designs": ("design_architecture",),
    "quadlab.model.actuation": ("hover",),
}


@pytest.fixture
def no_compute(monkeypatch):
    """Make every computation fail the test; returns the list of the ones attempted."""
    import importlib

    called: list[str] = []
    for mod, names in _COMPUTE.items():
        m = importlib.import_module(mod)
        for name in names:

            def boom(*a, _n=f"{mod}.{name}", **k):
                called.append(_n)
                raise AssertionError(f"{_n} was called before the input was refused")

            monkeypatch.setattr(m, name, boom)
    return called


def _refused(args, option, called, *, contains=()):
    """Run ``quadlab ARGS``; assert rc 2, one stderr line naming ``option``, nothing computed."""
    res = runner.invoke(app, args)
    err = res.stderr
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    assert not called, called
    assert "Traceback" not in res.output
    assert res.stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: ") and option in lines[0], lines[0]
    for text in contains:
        assert text in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------------------------
# Item 3: outputs checked before computing
# --------------------------------------------------------------------------------------------

_OUT_COMMANDS = [
    ["step", "-a", "lqr-cascade"],
    ["robustness", "-a", "lqr-cascade"],
    ["track", "-a", "fl-static"],
    ["study", "--quick"],
]


@pytest.mark.parametrize("cmd", _OUT_COMMANDS, ids=lambda c: c[0])
def test_out_existing_file_is_refused_before_computing(cmd, tmp_path, no_compute):
    f = tmp_path / "a-file"
    f.write_text("x")
    _refused([*cmd, "--out", str(f)], "--out", no_compute, contains=("not a directory",))
    assert f.read_text() == "x"


@pytest.mark.parametrize("cmd", _OUT_COMMANDS, ids=lambda c: c[0])
def test_out_under_a_file_is_refused_before_computing(cmd, tmp_path, no_compute):
    f = tmp_path / "a-file"
    f.write_text("x")
    line = _refused([*cmd, "--out", str(f / "sub" / "dir")], "--out", no_compute)
    assert f"{f} is a file" in line


@pytest.mark.parametrize("cmd", [*_OUT_COMMANDS, ["tune", "-a", "lqr-cascade", "-s", "x"]])
def test_out_that_cannot_be_written_is_refused_before_computing(
    cmd, tmp_path, no_compute, monkeypatch
):
    # What a read-only file system answers (the probe file cannot be created); the real
    # read-only mount is tested below where the machine allows it.
    import tempfile

    def erofs(*a, **k):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tempfile, "mkstemp", erofs)
    target = tmp_path / ("t.toml" if cmd[0] == "tune" else "out")
    _refused([*cmd, "--out", str(target)], "--out", no_compute, contains=("Read-only",))
    assert not target.exists()


def test_tune_out_is_checked_before_the_search(tmp_path, no_compute):
    _refused(
        ["tune", "-a", "lqr-cascade", "-s", "height", "--out", str(tmp_path)],
        "--out",
        no_compute,
        contains=("is a directory",),
    )
    f = tmp_path / "file"
    f.write_text("x")
    _refused(
        ["tune", "-a", "lqr-cascade", "-s", "height", "--out", str(f / "t.toml")],
        "--out",
        no_compute,
    )


def test_out_under_proc_is_refused(no_compute):
    if not Path("/proc/sys").is_dir():
        pytest.skip("no /proc/sys here")
    _refused(["step", "-a", "lqr-single", "--out", "/proc/sys/quadlab/x"], "--out", no_compute)


def test_out_write_failure_after_computing_is_one_line(tmp_path, monkeypatch):
    """A disk that fills up after the checks: still one line naming --out, no traceback."""
    from quadlab import io_edge
    from quadlab.studies import tune

    class Fake:
        def to_toml(self):
            return "[design]\n"

        def to_dict(self):
            return {}

    monkeypatch.setattr(tune, "run_tune", lambda *a, **k: Fake())

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(io_edge, "write_atomic", full)
    out = tmp_path / "t.toml"
    res = runner.invoke(app, ["tune", "-a", "lqr-cascade", "-s", "x", "--out", str(out)])
    assert res.exit_code == 2 and "Traceback" not in res.output
    last = res.stderr.strip().splitlines()[-1]
    assert last == f"error: --out {out}: cannot write: No space left on device"


def _unshare_ok() -> bool:
    if shutil.which("unshare") is None or shutil.which("mount") is None:
        return False
    try:
        r = subprocess.run(
            ["unshare", "--mount", "--map-root-user", "true"], capture_output=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


@pytest.mark.slow
@pytest.mark.skipif(not _unshare_ok(), reason="needs unshare --map-root-user to mount a ro fs")
def test_read_only_file_system_real_mount(tmp_path):
    """Each command on a real read-only tmpfs (mounted in a private mount namespace)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    quadlab = [sys.executable, "-m", "quadlab.cli"]
    cmds = [
        [*quadlab, *c, "--out", str(ro / "out")]
        for c in (["step", "-a", "lqr-single"], ["robustness", "-a", "lqr-single"], ["study"])
    ]
    cmds.append([*quadlab, "tune", "-a", "lqr-single", "-s", "x", "--out", str(ro / "t.toml")])
    script = f"mount -t tmpfs -o ro tmpfs {ro} || exit 99\n" + "".join(
        " ".join(c) + ' 2>>"$ERR"; echo $? >>"$RC"\n' for c in cmds
    )
    err, rcs = tmp_path / "err", tmp_path / "rc"
    env = {**os.environ, "ERR": str(err), "RC": str(rcs), "OPENBLAS_NUM_THREADS": "1"}
    r = subprocess.run(
        ["unshare", "--mount", "--map-root-user", "sh", "-c", script], env=env, timeout=120
    )
    if r.returncode == 99:
        pytest.skip("cannot mount a tmpfs here")
    assert rcs.read_text().split() == ["2"] * len(cmds)
    lines = err.read_text().strip().splitlines()
    assert len(lines) == len(cmds), lines
    assert all(ln.startswith("error: --out ") and "Read-only file system" in ln for ln in lines)


# --------------------------------------------------------------------------------------------
# Item 3: memory estimated before allocating
# --------------------------------------------------------------------------------------------


def test_bench_huge_batch_refused_with_estimate(no_compute):
    line = _refused(["bench", "--batch", "100000000"], "--batch", no_compute)
    assert "needs about" in line and "TiB" in line and "available" in line


def test_track_huge_duration_refused_with_estimate(no_compute):
    line = _refused(["track", "-a", "fl-static", "--duration", "1e9"], "--duration", no_compute)
    # 1e11 samples of 1.15 kB (TRACK_BYTES_PER_SAMPLE) = 1.15e14 B = 105 TiB
    assert io.TRACK_BYTES_PER_SAMPLE == 1150
    assert "needs about 105 TiB" in line


def test_robustness_grid_memory_refused(no_compute, monkeypatch):
    monkeypatch.setattr(io, "available_memory_bytes", lambda: 2**30)
    scales = ",".join(f"{1 + i / 100:g}" for i in range(100))
    line = _refused(
        ["robustness", "-a", "lqr-single", "--mass-scale", scales, "--inertia-scale", scales],
        "--mass-scale × --inertia-scale",
        no_compute,
    )
    assert "10,000 plants" in line and "1 GiB is available" in line


def test_study_memory_refused(no_compute, monkeypatch):
    monkeypatch.setattr(io, "available_memory_bytes", lambda: 100 * 2**20)
    monkeypatch.setattr(io, "machine_cores", lambda: 2)
    line = _refused(["study", "--workers", "2"], "the study on 2 local workers", no_compute)
    assert "4 processes" in line


def _peak(fn) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.slow
def test_memory_estimates_bound_the_measured_peaks():
    """The estimates are at least the measured peak (tracemalloc sees NumPy's buffers), and the
    per-sample constants are at most 25 % (simulator) and 60 % (tracking) above the measured
    growth per recorded sample."""
    from quadlab.control.factory import make_controller
    from quadlab.model.params import VehicleParams, as_batch
    from quadlab.sim.references import step_reference
    from quadlab.sim.simulate import simulate
    from quadlab.studies.robustness import DURATION_S, run_robustness
    from quadlab.studies.track import run_track

    p = VehicleParams.ardrone2()
    ctrl = make_controller("lqr-cascade", p)
    ref = step_reference([1.0, -1.0, 1.0, 0.5])
    # compile outside the measurement, both kernels: a batch from LANES_MIN_BATCH runs in SIMD
    # lanes (quadlab.sim.loop), whose first compile alone allocates over a gigabyte
    from quadlab.sim.loop import LANES_MIN_BATCH

    simulate(ctrl, as_batch(p, 2), ref, 0.1)
    simulate(ctrl, as_batch(p, LANES_MIN_BATCH), ref, 0.1)
    n = 1000
    peaks = {}
    for t in (0.2, 1.0):
        peaks[t] = _peak(lambda t=t: simulate(ctrl, as_batch(p, n), ref, t))
        est = io.simulation_bytes(n, t)
        assert peaks[t] <= est <= 1.5 * peaks[t], (t, peaks[t], est)
    slope = (peaks[1.0] - peaks[0.2]) / (n * 80)  # bytes per vehicle and control sample
    assert slope <= io.SIM_BYTES_PER_SAMPLE <= 1.25 * slope, slope

    grid = tuple(1 + 0.01 * i for i in range(12))
    peak = _peak(lambda: run_robustness("lqr-single", p, grid, (1.0,)))
    est = io.simulation_bytes(len(grid), DURATION_S)
    assert peak <= est <= 1.5 * peak, (peak, est)

    run_track("fl-static", p, duration_s=0.5)
    peaks = {d: _peak(lambda d=d: run_track("fl-static", p, duration_s=d)) for d in (2.0, 5.0)}
    slope = (peaks[5.0] - peaks[2.0]) / 300
    # the growth per sample varies between runs (0.91–1.10 kB measured): a bound, not a fit
    assert slope <= io.TRACK_BYTES_PER_SAMPLE <= 1.6 * slope, slope
    for d, pk in peaks.items():
        assert pk <= io.simulation_bytes(1, d, per_sample=io.TRACK_BYTES_PER_SAMPLE)


def test_fmt_bytes():
    assert io.fmt_bytes(745 * 2**30) == "745 GiB"
    assert io.fmt_bytes(1536) == "1.5 KiB"
    assert io.fmt_bytes(2**40 * 4096) == "4,096 TiB"


# --------------------------------------------------------------------------------------------
# Item 4: input accepted without sense
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, option",
    [
        (["track", "-a", "fl-static", "--seed", "-1"], "--seed"),
        (["study", "--seed", "-1"], "--seed"),
        (["tune", "-a", "lqr-cascade", "-s", "x", "--seed", "-1"], "--seed"),
        (["track", "-a", "fl-static", "--seed", str(2**64)], "--seed"),
        (["design", "--dt", "10"], "--dt"),
        (["design", "--dt", "1e9"], "--dt"),
        (["design", "--dt", "0"], "--dt"),
        (["design", "--dt", "-0.01"], "--dt"),
        (["design", "--dt", "0.0155"], "--dt"),
        (["design", "--dt", "1e-4"], "--dt"),
        (["design", "--dt", "nan"], "--dt"),
        (["design", "-a", "pid"], "--architecture"),
        (["step", "-a", "pid"], "--architecture"),
        (["step", "-a", "lqr-single", "--integrator", "trapezoid"], "--integrator"),
        (["robustness", "-a", "lqr-single", "--integrator", "x"], "--integrator"),
        (["robustness", "-a", "lqr-single", "--mass-scale", "1,a"], "--mass-scale"),
        (["robustness", "-a", "lqr-single", "--inertia-scale", "inf"], "--inertia-scale"),
        (["robustness", "-a", "lqr-single", "--inertia-scale", ""], "--inertia-scale"),
        (["track", "-a", "fl-static", "--attitude-filter", "ekf"], "--attitude-filter"),
        (["track", "-a", "fl-static", "--duration", "0"], "--duration"),
        (["track", "-a", "fl-static", "--duration", "nan"], "--duration"),
        (["track", "-a", "fl-static", "--duration", "1.005"], "--duration"),
        (["track", "-a", "fl-static", "--integrator", "x"], "--integrator"),
        (["tune", "-a", "lqr-cascade", "-s", "heigth"], "--subsystem"),
        (["tune", "-a", "fl-dynamic", "-s", "x"], "--subsystem"),
        (["tune", "-a", "lqr-cascade", "-s", "x", "--generations", "0"], "--generations"),
        (["tune", "-a", "lqr-cascade", "-s", "x", "--generations", "1000000"], "--generations"),
        (["tune", "-a", "lqr-cascade", "-s", "x", "--population", "1"], "--population"),
        (["tune", "-a", "lqr-cascade", "-s", "x", "--population", "100000"], "--population"),
        (["tune", "-a", "lqr-cascade", "-s", "x", "--workers", "0"], "--workers"),
        (["study", "--workers", "0"], "--workers"),
        (["study", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers"),
        (["study", "--scheduler", "localhost"], "--scheduler"),
        (["tune", "-a", "lqr-cascade", "-s", "x", "--scheduler", "tcp://"], "--scheduler"),
        (["bench", "--batch", "0"], "--batch"),
        # Click's own parse errors, also one line
        (["track", "-a", "fl-static", "--seed", "abc"], "--seed"),
        (["design", "--dt", "fast"], "--dt"),
        (["track"], "--architecture"),
        (["tune", "-a", "lqr-cascade"], "--subsystem"),
        (["step", "-a", "lqr-single", "--bogus"], "--bogus"),
        (["nosuch"], "nosuch"),
        (["bench", "-a", "pid"], "--architecture"),
    ],
)
def test_bad_option_is_one_line_naming_it(args, option, no_compute):
    _refused(args, option, no_compute)


def test_tune_work_limit_names_both_options_and_the_estimate(no_compute):
    line = _refused(
        ["tune", "-a", "lqr-cascade", "-s", "x", "--generations", "10000", "--population", "200"],
        "--generations 10,000 × --population 200",
        no_compute,
    )
    # 2e6 candidates × 8 ms = 16,000 s = 4.4 h
    assert "2,000,000 candidate simulations (about 4 h on one core" in line


def test_tune_prints_its_work_estimate(monkeypatch):
    from quadlab.studies import tune

    seen = {}

    def fake(arch, sub, params, **k):
        seen.update(k)
        raise ValueError("stop here")

    monkeypatch.setattr(tune, "run_tune", fake)
    res = runner.invoke(
        app, ["tune", "-a", "lqr-cascade", "-s", "x", "--generations", "3", "--population", "5"]
    )
    assert res.exit_code == 2 and seen["generations"] == 3 and seen["population"] == 5
    first = res.stderr.splitlines()[0]
    assert "3 generations × 5 candidates = 15 step simulations" in first


@pytest.mark.parametrize("cmd", [["study"], ["tune", "-a", "lqr-cascade", "-s", "x"]])
def test_more_workers_than_cores_are_capped_with_a_warning(cmd, monkeypatch):
    """Decision (docs/cli.md): cap at the cores and say so, rather than run 1000 processes."""
    from quadlab.studies import study, tune

    seen = {}

    def fake(*a, config, **k):
        seen["workers"] = config.workers
        raise ValueError("stop here")

    monkeypatch.setattr(study, "run_study", fake)
    monkeypatch.setattr(tune, "run_tune", fake)
    monkeypatch.setattr(io, "machine_cores", lambda: 2)
    res = runner.invoke(app, [*cmd, "--workers", "1000"])
    assert seen["workers"] == 2
    warn = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
    assert warn == [
        "warning: --workers 1000 is more than the 2 cores this process may use; using 2 "
        "(more processes than cores only compete for them)"
    ]


def test_workers_within_cores_are_kept():
    assert io.resolve_workers(1, None) == (1, None)
    assert io.resolve_workers(None, None) == (None, None)
    assert io.resolve_workers(None, "tcp://127.0.0.1:8786") == (None, None)


def test_check_dt_accepts_whole_milliseconds_in_range():
    for dt in (0.001, 0.002, 0.01, 0.02, 0.05, 0.1):
        assert io.check_dt(dt) == dt


def test_error_message_is_printed_literally_on_one_line(capsys):
    """A message holding a TOML table name must not lose it to Rich markup (item 4: it printed
    "error: : unknown subsystem"), and a long or multi-line one is not wrapped."""
    msg = "[design.lqr-cascade.heigth]: unknown subsystem; allowed: " + ", ".join(["x"] * 60)
    io.print_error(ValueError(msg + "\nsecond line"))
    assert capsys.readouterr().err == f"error: {msg}; second line\n"


def test_missing_config_is_one_line(tmp_path, no_compute):
    _refused(["design", "--config", str(tmp_path / "missing.toml")], "missing.toml", no_compute)


# --------------------------------------------------------------------------------------------
# Item 5: help that does not mislead
# --------------------------------------------------------------------------------------------

_COMMANDS = ("vehicle", "design", "step", "robustness", "track", "tune", "study", "bench")


def _help(*cmd) -> str:
    res = runner.invoke(app, [*cmd, "--help"], terminal_width=100)
    assert res.exit_code == 0, res.output
    return res.stdout


@pytest.mark.parametrize("cmd", _COMMANDS)
def test_help_shows_brackets_and_no_bool_metavar(cmd):
    text = _help(cmd)
    assert "<bool>" not in text
    if "--config" in text:
        flat = " ".join(text.split())
        assert "with [vehicle], [design.ARCH.SUB] and/or [estimation] tables" in flat


@pytest.mark.parametrize("cmd", ["step", "robustness", "track"])
def test_out_help_says_parquet(cmd):
    flat = " ".join(_help(cmd).split())
    assert "figures (PNG) and the simulated signals (Parquet)" in flat
    assert "CSV" not in flat


def test_study_out_help_lists_what_is_written():
    flat = " ".join(_help("study").split())
    assert "report.html, results.json and data/ (Parquet, CSV and TOML)" in flat


def test_tune_help_lists_the_subsystems_of_each_architecture():
    from quadlab.studies.tune import tunable_subsystems

    assert TUNABLE_SUBSYSTEMS == {a: tunable_subsystems(a) for a in ARCHITECTURES}
    flat = " ".join(_help("tune").split())
    for a, subs in TUNABLE_SUBSYSTEMS.items():
        assert f"{a}: {', '.join(subs)}" in flat.replace("- ", "-")


def test_version():
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.stdout == f"quadlab {__version__}\n"


def test_help_does_not_import_the_numerical_stack():
    """``quadlab --help`` loads Typer and Rich only: no NumPy, SciPy, python-control, Numba or
    Matplotlib (they took 1.5–2.6 s; docs/cli.md has the timings)."""
    code = (
        "import sys\n"
        "from quadlab.cli import app\n"
        "try:\n    app(['--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = ('numpy', 'scipy', 'control', 'numba', 'matplotlib', 'pandas')\n"
        "print(json.dumps(sorted(m for m in heavy if m in sys.modules)))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", "import json\n" + code],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) == []


def test_json_output_still_one_object():
    res = runner.invoke(app, ["vehicle", "--json"])
    assert res.exit_code == 0
    assert json.loads(res.stdout)["params"]["m"] == 0.46


def test_config_directory_is_refused_naming_the_option(tmp_path):
    """A --config that is a directory is bad input: one line naming --config, exit code 2."""
    res = runner.invoke(app, ["vehicle", "--config", str(tmp_path)])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert res.stderr.strip().splitlines() == [f"error: --config {tmp_path}: not a file"]


def test_unforeseen_os_error_is_one_line_without_traceback(monkeypatch):
    """An OSError no check foresaw ends in one line, exit code 1, not a traceback."""
    from quadlab.model import actuation

    def unreadable(*a, **k):
        raise PermissionError(13, "Permission denied", "/some/table")

    monkeypatch.setattr(actuation, "hover", unreadable)
    res = runner.invoke(app, ["vehicle"])
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert res.stderr.strip().splitlines() == ["error: /some/table: Permission denied"]


def test_memory_error_is_one_line(monkeypatch):
    from quadlab.model import actuation

    def oom(*a, **k):
        raise MemoryError

    monkeypatch.setattr(actuation, "hover", oom)
    res = runner.invoke(app, ["vehicle"])
    assert res.exit_code == 1
    assert res.stderr.strip().splitlines() == [
        "error: out of memory (docs/cli.md: how each command estimates its memory)"
    ]
