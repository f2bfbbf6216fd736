"""Process exit for the command-line tools."""

from __future__ import annotations

import os
import sys


def exit_now(code: int) -> None:
    """Exit without the interpreter's teardown.

    After a recording or a dataset read, a C++ thread pool of the stack (seen now and then,
    with pyarrow/torch loaded) can abort the process during interpreter shutdown ("terminate
    called without an active exception"), turning a finished, successful run into exit code
    134. Every file is closed by the time the commands call this, so skipping the teardown
    loses nothing.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
