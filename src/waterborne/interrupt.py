"""Ctrl-C that always stops a command: SIGINT taken by a watcher thread, not by a solver.

Solver libraries install their own SIGINT handlers while they solve (OSQP's C library
does, and then ends only that one solve as "interrupted"; the closed loop treats it as a
failed solve, recovers and goes on), so Python's handler saw only some Ctrl-Cs. Here a
command runs inside :func:`sigint_guard`:

* SIGINT is *blocked* in the main thread before anything else is imported; threads and
  worker processes made later inherit the mask, so no handler anywhere ever runs for it,
  whoever installed one;
* one watcher thread takes the signal with ``sigwait`` and raises ``KeyboardInterrupt``
  in the main thread (``_thread.interrupt_main``), which unwinds through the job: output
  folders are left as they were (:mod:`waterborne.jobs.folders`), worker processes stop;
* if the main thread does not acknowledge it within :data:`GRACE_S` (it is inside one
  long C call, e.g. a MILP solve), or at a second Ctrl-C, the watcher runs the cleanups
  registered with :func:`on_hard_exit`, prints the one-line message and exits with
  :data:`EXIT_CODE` itself.

The one line says what was left: :func:`set_note` is kept current by the output folder (and by
``waterborne run``, whose tables streamed to Parquet are kept in ``OUT.partial``: a sink
registered with :func:`on_hard_exit` closes its file on the row groups written, docs/outputs.md).
Where ``pthread_sigmask`` does not exist (Windows), Python's default handling stays.
"""

from __future__ import annotations

import _thread
import os
import signal
import sys
import threading
from contextlib import contextmanager
from typing import Callable, Iterator

#: seconds the main thread has to react before the watcher exits the process itself
GRACE_S = 1.0
#: exit status of an interrupted command (128 + SIGINT, as shells report it)
EXIT_CODE = 130

_state_lock = threading.Lock()
_cleanups: list[Callable[[], None]] = []
_note = "no output written"
_requested = threading.Event()  # a Ctrl-C arrived
_acknowledged = threading.Event()  # the main thread is unwinding from it
_finished = False  # the interrupted message was printed (by main or by the watcher)
_stop = threading.Event()


def set_note(note: str) -> None:
    """What an interruption leaves behind, for the one-line message (e.g. "no output written")."""
    global _note
    _note = note


def message() -> str:
    """The line printed when a command is interrupted."""
    return f"interrupted: {_note}"


def requested() -> bool:
    """True once Ctrl-C was pressed during the guarded command."""
    return _requested.is_set()


def acknowledge() -> None:
    """The main thread caught the KeyboardInterrupt and is cleaning up: the watcher waits."""
    _acknowledged.set()


def on_hard_exit(fn: Callable[[], None]) -> Callable[[], None]:
    """Register ``fn`` to run if the watcher has to exit the process; returns its remover."""
    with _state_lock:
        _cleanups.append(fn)

    def remove() -> None:
        with _state_lock:
            if fn in _cleanups:
                _cleanups.remove(fn)

    return remove


def finish() -> bool:
    """Claim the right to print the message and exit; False if the watcher already did."""
    global _finished
    with _state_lock:
        if _finished:
            return False
        _finished = True
        return True


def _hard_exit() -> None:
    if not finish():
        return
    with _state_lock:
        fns = list(reversed(_cleanups))
    for fn in fns:
        try:
            fn()
        except BaseException:  # noqa: BLE001 - cleaning up as much as possible, then leaving
            pass
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except BaseException:  # noqa: BLE001
            pass
    try:
        os.write(2, (message() + "\n").encode())
    finally:
        os._exit(EXIT_CODE)


def _watch() -> None:
    while True:
        signal.sigwait({signal.SIGINT})
        if _stop.is_set():
            return
        if _requested.is_set():  # second Ctrl-C: leave now
            _hard_exit()
            return
        _requested.set()
        _thread.interrupt_main()
        if not _acknowledged.wait(GRACE_S) and not _stop.is_set():
            _hard_exit()
            return


@contextmanager
def sigint_guard() -> Iterator[None]:
    """Run the body with SIGINT blocked and watched (see the module docstring)."""
    global _finished, _note
    usable = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    if not usable:
        yield
        return
    _requested.clear()
    _acknowledged.clear()
    _stop.clear()
    _finished = False
    _note = "no output written"
    old_handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    watcher = threading.Thread(target=_watch, name="waterborne-sigint", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        _stop.set()
        if watcher.is_alive():
            try:
                signal.pthread_kill(watcher.ident, signal.SIGINT)
            except (ProcessLookupError, OSError):
                pass
            watcher.join(2.0)
        with _state_lock:
            _cleanups.clear()
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        signal.signal(signal.SIGINT, old_handler)
