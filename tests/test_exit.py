"""The console entry point's exit: ``sys.exit``'s status, the atexit handlers run, buffered
output flushed, the pool's fork server stopped (no process left), a live thread joined."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from processes import pid_gone
from quadlab._exit import _status


@pytest.mark.parametrize(("code", "status"), [(None, 0), (0, 0), (2, 2), (256 + 3, 3)])
def test_status_is_that_of_sys_exit(code, status):
    assert _status(code) == status


def test_a_message_is_printed_and_gives_status_1(capsys):
    assert _status("bad input") == 1
    assert capsys.readouterr().err == "bad input\n"


def _run(body: str, tmp_path) -> subprocess.CompletedProcess:
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(body))
    return subprocess.run(
        [sys.executable, str(script), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


@pytest.mark.skipif(
    "forkserver" not in __import__("multiprocessing").get_all_start_methods(),
    reason="needs forkserver",
)
def test_exit_now_runs_atexit_flushes_and_stops_the_fork_server(tmp_path):
    proc = _run(
        """
        import atexit, multiprocessing, pathlib, sys
        from multiprocessing import forkserver
        from quadlab._exit import exit_now

        if __name__ == "__main__":
            out = pathlib.Path(sys.argv[1])
            atexit.register(lambda: (out / "atexit").write_text("ran"))
            multiprocessing.get_context("forkserver")
            forkserver.ensure_running()
            (out / "server").write_text(str(forkserver._forkserver._forkserver_pid))
            sys.stdout.write("buffered, no newline")
            exit_now(3)
        """,
        tmp_path,
    )
    assert proc.returncode == 3, proc.stderr
    assert proc.stdout == "buffered, no newline"
    assert (tmp_path / "atexit").read_text() == "ran"
    assert pid_gone(int((tmp_path / "server").read_text()))


def test_a_running_thread_is_joined_as_by_a_normal_exit(tmp_path):
    proc = _run(
        """
        import pathlib, sys, threading, time
        from quadlab._exit import exit_now

        out = pathlib.Path(sys.argv[1])

        def late():
            time.sleep(0.3)
            (out / "thread").write_text("done")

        threading.Thread(target=late).start()
        exit_now(4)
        """,
        tmp_path,
    )
    assert proc.returncode == 4, proc.stderr
    assert (tmp_path / "thread").read_text() == "done"
