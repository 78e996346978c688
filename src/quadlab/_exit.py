"""Leave the ``quadlab`` command without tearing down its interpreter.

After a study the process holds the numerical stack, Numba's loaded kernels, the results and a
report's figures. Python's normal exit frees all of it object by object: about 1 s after the
last line was printed (``quadlab study --quick``, measured from the shell, docs/benchmarks.md).
The pool's fork server then does the same with its own copy of the stack (about 0.7 s more),
and whatever reads the command's stderr through a pipe (a CI log, ``quadlab bench``) waits for
it, since the server holds that pipe too.

:func:`exit_now` does what matters of a normal exit and skips the teardown: it runs the
``atexit`` handlers (``multiprocessing``'s cleanup, ``tempfile``'s and every
``weakref.finalize``), stops the fork server at once, flushes stdout and stderr, then calls
``os._exit``. Every file the commands write is closed before they return. Only the console
entry point uses it; with a non-daemon thread still running it exits normally (which joins it).
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
from typing import NoReturn

__all__ = ["exit_now", "stop_fork_server"]


def stop_fork_server() -> None:
    """Stop ``multiprocessing``'s fork server, if this process started one: ``SIGTERM`` (its
    default action ends it at once, no teardown), then the module's own stop (reap it, remove
    its socket), so that a later pool starts a new one."""
    forkserver = sys.modules.get("multiprocessing.forkserver")
    server = getattr(forkserver, "_forkserver", None)
    pid = getattr(server, "_forkserver_pid", None)
    if server is None or pid is None:
        return
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    server._stop()


def _status(code: str | int | None) -> int:
    """The exit status ``sys.exit(code)`` gives (a message is printed on stderr)."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


def exit_now(code: str | int | None = 0) -> NoReturn:
    """Exit with ``sys.exit``'s status for ``code``, without the interpreter's teardown."""
    others = [
        t for t in threading.enumerate() if t is not threading.main_thread() and not t.daemon
    ]
    if any(t.is_alive() for t in others):
        sys.exit(code)
    status = _status(code)
    stop_fork_server()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more can be shown
            pass
    os._exit(status)
