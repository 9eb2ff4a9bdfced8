"""The user's interrupts: SIGINT (Ctrl-C) and SIGTERM end a command cleanly, wherever they arrive.

:class:`Interrupts` (installed by the CLI for every command) turns both
signals into a ``KeyboardInterrupt`` in the main thread and remembers which
signal came, so that

* the command ends as an interrupt (exit status 130 for SIGINT, 143 for
  SIGTERM, ``128 + signal``) and not as a failure, with the results so far
  kept and every temporary folder removed by the code that owns it (``with``
  blocks, ``finally``);
* an interrupt that arrives while an FMU's Python code runs, which the FMU
  turns into an FMI error, is still the user's interrupt and not an FMU
  failure: :func:`requested` says so to whoever sees the error.
"""

from __future__ import annotations

import contextlib
import signal
import threading

#: The signal that interrupted this process (None: none yet).
_received = None


def requested():
    """The signal number of the interrupt received (``SIGINT`` or ``SIGTERM``), or None."""
    return _received


def exit_status(default: int = 130) -> int:
    """The conventional exit status of the interrupt received: ``128 + signal`` (130 SIGINT, 143 SIGTERM)."""
    return 128 + _received if _received is not None else default


def forget_handled_interrupt():
    """Tell CPython that the interrupt was handled, so that the process ends with the command's exit status.

    CPython 3.11 marks a ``KeyboardInterrupt`` that interrupts code run by ``exec()`` of a string (as
    ``dataclasses`` and ``namedtuple`` make their methods: matplotlib does while it draws) as unhandled,
    even when it is caught, and at exit kills the process with SIGINT instead of returning its status:
    a SIGTERM'd ``rendezvous run`` then ended as killed by SIGINT (exit -2 to ``subprocess``), not with
    143, about one time in ten when the signal came while the plots were drawn. Clearing the flag
    (``_Py_UnhandledKeyboardInterrupt``) restores the status. A Python without that flag is left as it is.
    """
    try:
        import ctypes

        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0
    except (AttributeError, ValueError, OSError):
        pass


#: Blocks that must finish (clean-up) in progress: an interrupt meanwhile waits for them (:func:`deferred`).
_deferring = 0
_pending = False


def _handler(signum, frame):
    global _received, _pending
    if _received is None:
        _received = signum
    if _deferring:
        _pending = True
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def deferred():
    """Hold an interrupt (SIGINT, SIGTERM) while the block runs, and raise it once the block is done.

    For clean-up that must finish (removing a temporary folder, freeing an FMU): an interrupt that
    arrives in the middle of it would leave half a folder behind. Only with :class:`Interrupts`
    installed (the CLI); elsewhere the block runs as it is.
    """
    global _deferring, _pending
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1
        if not _deferring and _pending:
            _pending = False
            raise KeyboardInterrupt


def hold():
    """Begin a block that an interrupt must not split (a :func:`deferred` without the context manager's cost,
    for a loop); end it with :func:`release`, in a ``finally``."""
    global _deferring
    _deferring += 1


def release():
    """End a :func:`hold` block: an interrupt that came meanwhile is raised now."""
    global _deferring, _pending
    _deferring -= 1
    if not _deferring and _pending:
        _pending = False
        raise KeyboardInterrupt


def remove_tree(path):
    """``shutil.rmtree(path, ignore_errors=True)``, whole even if the user interrupts meanwhile."""
    import shutil

    with deferred():
        shutil.rmtree(path, ignore_errors=True)


class Interrupts:
    """Install the handlers for SIGINT and SIGTERM (main thread only) and restore the old ones on exit."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __enter__(self):
        global _received, _pending
        _received, _pending = None, False
        self.old = {}
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self.old[s] = signal.signal(s, _handler)
        return self

    def __exit__(self, *exc):
        for s, h in self.old.items():
            signal.signal(s, h)
