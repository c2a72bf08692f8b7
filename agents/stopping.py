"""Graceful stops on SIGINT (Ctrl-C) and SIGTERM, and critical sections that no signal interrupts.

``train.py`` installs :func:`install` first thing. Then:

* the first SIGINT or SIGTERM only *requests* a stop: the trainer ends training at the next env step
  (:class:`agents.callbacks.StopOnSignalCallback`), or before it starts, commits a consistent checkpoint
  and exits with 128 + the signal number (130 for SIGINT, 143 for SIGTERM);
* a second signal repeats the request (so two Ctrl-C presses 20 ms apart save one checkpoint);
* a third one, while PPO is learning, stops it at once (``KeyboardInterrupt``): the trainer still commits
  a checkpoint;
* inside :func:`critical` (every checkpoint commit and every ``run_config.json`` write) signals are only
  recorded, never raised, so that no signal can leave half-written files.

The handler writes with :func:`os.write` (a ``print`` from a signal handler can collide with a ``print``
it interrupted). Nothing heavy is imported here: ``train.py`` imports this module before torch.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator

__all__ = [
    "EXIT_CODES",
    "critical",
    "exit_code",
    "forcible",
    "ignore_for_exit",
    "install",
    "installed",
    "received",
    "reset",
    "stop_requested",
    "uninstall",
]

#: Signals handled, with the exit status of a run they stop (the shell's 128 + N convention).
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
#: Signals received before a forced stop (while learning) is allowed.
FORCE_AFTER = 3


class _State:
    def __init__(self) -> None:
        self.installed = False
        self.previous: dict[int, object] = {}
        self.first: int | None = None
        self.count = 0
        self.critical_depth = 0
        self.forcible_depth = 0
        self.prog = "train.py"


_state = _State()


def _say(text: str) -> None:
    try:
        os.write(2, f"{_state.prog}: {text}\n".encode())
    except OSError:  # pragma: no cover - stderr closed
        pass


def _handler(signum: int, frame) -> None:  # noqa: ARG001 - the signal-handler signature
    _state.count += 1
    if _state.first is None:
        _state.first = signum
    name = signal.Signals(signum).name
    if _state.critical_depth > 0:
        _say(f"{name} received while saving a checkpoint: finishing the save first")
        return
    if _state.count == 1:
        _say(f"{name} received: stopping at the next step and saving a checkpoint")
        return
    if _state.count >= FORCE_AFTER and _state.forcible_depth > 0:
        _say(f"{name} received again: stopping now (a checkpoint is still saved)")
        raise KeyboardInterrupt
    _say(f"{name} received again: already stopping, saving a checkpoint")


def install(prog: str = "train.py") -> bool:
    """Handle SIGINT and SIGTERM as described in the module docstring (idempotent).

    :param prog: the program name used in the messages.
    :return: True when this call installed the handlers, False when they were installed already or
        this is not the main thread (where Python cannot install signal handlers).
    """
    _state.prog = prog
    if _state.installed or threading.current_thread() is not threading.main_thread():
        return False
    for sig in EXIT_CODES:
        _state.previous[sig] = signal.signal(sig, _handler)
    _state.installed = True
    reset()
    return True


def uninstall() -> None:
    """Restore the handlers that :func:`install` replaced (and forget any received signal)."""
    if not _state.installed:
        return
    for sig, previous in _state.previous.items():
        signal.signal(sig, previous)
    _state.previous.clear()
    _state.installed = False
    reset()


def ignore_for_exit() -> None:
    """Ignore SIGINT and SIGTERM from now on: call it when the program's work is done, just before it
    exits. (At exit Python resets its handlers to the default, so that a signal arriving while the
    interpreter shuts down, which takes a while with torch loaded, would kill the finished process with
    status -2 or -15; ignored signals it leaves ignored.)"""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in EXIT_CODES:
        signal.signal(sig, signal.SIG_IGN)
    _state.installed = False
    _state.previous.clear()


def installed() -> bool:
    """Whether :func:`install` is in effect."""
    return _state.installed


def reset() -> None:
    """Forget the signals received so far."""
    _state.first = None
    _state.count = 0


def stop_requested() -> bool:
    """Whether a handled signal arrived since :func:`install` or :func:`reset`."""
    return _state.first is not None


def received() -> int | None:
    """The first signal received (``signal.SIGINT`` or ``signal.SIGTERM``), or None."""
    return _state.first


def exit_code(default: int = 130) -> int:
    """The exit status for a stopped run: 128 + the first signal's number, else ``default``."""
    return EXIT_CODES.get(_state.first, default) if _state.first is not None else default


@contextlib.contextmanager
def critical() -> Iterator[None]:
    """A block that SIGINT / SIGTERM cannot interrupt (they are recorded and acted on afterwards)."""
    _state.critical_depth += 1
    try:
        yield
    finally:
        _state.critical_depth -= 1


@contextlib.contextmanager
def forcible() -> Iterator[None]:
    """A block (PPO's ``learn``) that a third signal may interrupt with ``KeyboardInterrupt``."""
    _state.forcible_depth += 1
    try:
        yield
    finally:
        _state.forcible_depth -= 1
