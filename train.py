"""Train PPO on PiezoTail-v0: ``python train.py --help`` (the code is in :mod:`agents.train`).

SIGINT and SIGTERM are handled from the first line (before torch and the env are imported), so that a
signal at any moment ends in a consistent, resumable run folder (see :mod:`agents.stopping`).
"""

import sys

from agents import stopping

stopping.install("train.py")

from agents.train import main  # noqa: E402 - after the signal handlers

if __name__ == "__main__":
    try:
        code = main()
    finally:  # finished, stopped or refused: a late signal must not turn the exit status into -2 / -15
        stopping.ignore_for_exit()
    sys.exit(code)
