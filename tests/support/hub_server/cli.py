"""``python -m support.hub_server --root DIR [--port N]``: serve a test Hub until SIGINT/SIGTERM.

The signals are blocked and waited for (`signal.sigwait`) in the main thread, so the server
stops promptly on either one even when it inherited SIGINT ignored (a background job of a
non-interactive shell does), and whatever its clients' connections are doing.
"""

from __future__ import annotations

import argparse
import signal
from pathlib import Path

from .server import LocalHub

STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m support.hub_server",
                                     description="Serve a Hugging Face Hub for tests (loopback only).")
    parser.add_argument("--root", required=True, type=Path, help="storage directory (created if missing)")
    parser.add_argument("--host", default="127.0.0.1", help="loopback address to bind (default: 127.0.0.1)")
    parser.add_argument("--port", type=int, default=0, help="port (default: 0, any free port)")
    parser.add_argument("--require-token", action="store_true", help="answer 401 to requests without a token")
    parser.add_argument("--quiet", action="store_true", help="do not log requests")
    args = parser.parse_args(argv)
    try:
        hub = LocalHub(args.root, host=args.host, port=args.port, require_token=args.require_token,
                       verbose=not args.quiet)
    except ValueError as exc:
        parser.error(f"--host: {exc}")
    for signum in STOP_SIGNALS:  # a handler, not SIG_IGN, so that the signal is delivered
        signal.signal(signum, lambda *_: None)
    # Blocked before the server threads start, so they inherit the mask and only sigwait sees them.
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    with hub:
        print(f"LocalHub serving {hub.root} at {hub.endpoint}", flush=True)
        print(f"  export HF_ENDPOINT={hub.endpoint} HF_HUB_DISABLE_XET=1", flush=True)
        received = signal.sigwait(STOP_SIGNALS)
        print(f"LocalHub stopping ({signal.Signals(received).name})", flush=True)
    return 0
