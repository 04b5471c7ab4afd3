"""How every process of ours starts and stops: the one entry the world's, the agents' and the
launcher's command lines share.

``run_entry(main, argv)`` calls ``main(argv)`` and exits with its code without interpreter
finalisation. Every file has been written (atomically) and every session closed by then; what
finalisation would add is the killing of zenoh's native callback threads, which aborts the
process now and then ("FATAL: exception not rethrown") instead of exiting with its code.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
from collections.abc import Callable

#: the levels ``--log-level`` and ``$SWARM_TWIN_LOG`` accept
LOG_LEVELS = ["DEBUG", "INFO", "WARNING", "ERROR"]


_interrupted = False


def interrupted() -> bool:
    """Did this process get Ctrl-C (SIGINT) or SIGTERM? True even where the KeyboardInterrupt
    it raised was lost on its way (a native call that turned it into an error of its own): a
    run that ends then is an interrupted one, whose results must not be written as a whole
    run's."""
    return _interrupted


def interrupt(signum=None, frame=None) -> None:
    """SIGINT handler (installed by :func:`run_entry`): note it, then raise KeyboardInterrupt."""
    global _interrupted
    _interrupted = True
    raise KeyboardInterrupt


def terminate_as_interrupt(signum, frame) -> None:
    """SIGTERM handler: the same clean path as Ctrl-C."""
    interrupt(signum, frame)


def run_entry(main: Callable[[list[str] | None], int], argv: list[str] | None) -> None:
    """``main(argv)``, then ``os._exit`` with its code (see the module docstring)."""
    # Ctrl-C stops every command, even one started where SIGINT is ignored (a background job
    # of a shell without job control, nohup-style launchers): Python installs no handler then
    signal.signal(signal.SIGINT, interrupt)
    try:
        code = main(argv)
    except SystemExit as e:  # argparse errors and --help
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except KeyboardInterrupt:  # a second SIGTERM / Ctrl-C while main was already unwinding
        code = 130
    # nothing is left to interrupt: a signal now must not print a traceback from a flush
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.stdout.flush()
    sys.stderr.flush()
    logging.shutdown()
    os._exit(code)
