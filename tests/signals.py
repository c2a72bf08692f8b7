"""Starting a command as an interactive shell would, for the tests that send it Ctrl-C (SIGINT).

A shell without job control starts background commands (``pytest ... &``, ``nohup ... &``) with SIGINT
ignored, and a child inherits an ignored signal across exec: Python then leaves it ignored and never
raises KeyboardInterrupt, so a Ctrl-C test would see its command run to the end. The command under
test must see SIGINT at its default, as it does when a user starts it from a terminal.
"""

from __future__ import annotations

import signal
import subprocess
from typing import Any


def popen_interactive(argv: list[str], **kwargs: Any) -> subprocess.Popen:
    """``subprocess.Popen(argv, **kwargs)`` with SIGINT at its default in the child.

    A handled signal is reset to the default across exec (an ignored one is not), so Python's own
    handler is installed here for the moment of the fork and the previous disposition restored.
    Call it from the main thread (where the tests run).
    """
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(argv, **kwargs)
    finally:
        signal.signal(signal.SIGINT, previous)
