"""Interruptions: SIGINT (Ctrl-C) and SIGTERM end a command cleanly, never inside an FMU call.

:func:`handled` installs the handlers for the length of a command. Outside an FMU a signal
raises :class:`Interrupted` at once. While FMUs are stepped (:func:`deferred`, the master's
loop) it is only noted: a Python-flavour FMU runs Python code, where an exception raised by a
signal handler would surface as the FMU's own failure. The master asks :func:`check` between
two chunks of communication steps (at most :data:`CHUNK` steps), so the run ends at a
communication point with every step before it recorded. A second signal raises at once.
"""

import signal
import threading
from contextlib import contextmanager

__all__ = ["Interrupted", "handled", "deferred", "listening", "check", "pending", "CHUNK", "name", "children_ignore_sigint"]

#: Most communication steps between two looks at a pending signal.
CHUNK = 2048

_state = {"deferred": 0, "pending": None, "listeners": []}


def name(signum):
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class Interrupted(BaseException):
    """A command ended by a signal; ``partial``: the rows recorded before it (or None).

    A BaseException, as KeyboardInterrupt is: library code's ``except Exception`` (Dask's
    client, fmpy) must not swallow it."""

    def __init__(self, signum, where="", partial=None):
        self.signum, self.partial = signum, partial
        super().__init__(f"interrupted by {name(signum)}{where}")

    @property
    def exit_status(self):
        """128 + the signal's number, as a shell reports a command a signal ended."""
        return 128 + int(self.signum)


def _handler(signum, frame):
    for listener in _state["listeners"]:
        listener(signum)
    if _state["deferred"] and _state["pending"] is None:
        _state["pending"] = signum
        return
    raise Interrupted(signum)


@contextmanager
def handled():
    """SIGINT and SIGTERM raise :class:`Interrupted` (or are deferred, see the module) in the
    block; the previous handlers come back after it. Only the main thread can install them;
    elsewhere the block runs with the handlers it has."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    _state["pending"] = None
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _state["pending"] = None


@contextmanager
def listening(callback):
    """In the block the handlers also call ``callback(signum)`` (C code that runs the handlers
    each cycle, the realtime loop, learns of a signal so)."""
    _state["listeners"].append(callback)
    try:
        yield
    finally:
        _state["listeners"].remove(callback)


@contextmanager
def deferred():
    """In the block a first signal is noted (:func:`pending`), not raised."""
    _state["deferred"] += 1
    try:
        yield
    finally:
        _state["deferred"] -= 1


def pending():
    """The number of a signal noted in a :func:`deferred` block, or None."""
    return _state["pending"]


def check(where="", partial=None):
    """Raise :class:`Interrupted` if a signal is pending."""
    if _state["pending"] is not None:
        raise Interrupted(_state["pending"], where, partial)


@contextmanager
def children_ignore_sigint():
    """Processes started in the block ignore SIGINT (the disposition SIG_IGN is inherited
    across exec: a Ctrl-C reaches the whole process group, and this process ends them), and
    a SIGINT that comes meanwhile is not lost: it is blocked in this thread too, and Linux
    keeps a blocked signal pending even while it is ignored, so it reaches this process's
    handler when the block ends."""
    if threading.current_thread() is not threading.main_thread() or \
            not hasattr(signal, "pthread_sigmask"):
        yield
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
