"""Keep N cores busy (``make test-loaded``): N Python busy loops until stopped.

Usage: ``python test/ros/cpu_hog.py [--workers N] [--watch PID]``. Stops on SIGTERM or
SIGINT, and by itself once the process ``--watch`` names has gone (so a killed make
leaves no hog behind).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import signal
import sys
import time


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _busy(watch: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    x = 0
    next_check = time.monotonic() + 1.0
    while True:
        for _ in range(100_000):
            x = (x * 1103515245 + 12345) & 0xFFFFFFFF
        if time.monotonic() >= next_check:
            if watch and not _alive(watch):
                return
            next_check = time.monotonic() + 1.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--watch", type=int, default=0, help="stop when this pid has gone")
    args = parser.parse_args()
    workers = [multiprocessing.Process(target=_busy, args=(args.watch,), daemon=True)
               for _ in range(args.workers)]
    for w in workers:
        w.start()

    def stop(*_: object) -> None:
        for w in workers:
            w.terminate()
        sys.exit(0)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    while any(w.is_alive() for w in workers):
        time.sleep(0.5)
    return 0


if __name__ == "__main__":
    sys.exit(main())
