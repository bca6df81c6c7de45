"""``python -m gaitdeck.hardware.dynamixel.emulator --model EX-106+ --ids 1-18``: serve an
emulated chain on a pty, print its device path, until interrupted (SIGINT / SIGTERM).

With ``--control-fd`` (not for people) it is the emulator process of a chain: :func:`.process.serve`.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from .chain import ServoChain
from .process import serve

PROG = "python -m gaitdeck.hardware.dynamixel.emulator"


def _parse_ids(text: str) -> list[int]:
    ids: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            ids += range(int(a), int(b) + 1)
        elif part:
            ids.append(int(part))
    return ids


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description="Serve an emulated Dynamixel chain on a pty until interrupted.")
    p.add_argument("--control-fd", type=int, help=argparse.SUPPRESS)
    p.add_argument("--model", default="EX-106+", help="servo model (EX-106+, RX-64, RX-28, MX-106(2.0))")
    p.add_argument("--ids", default="1-18", help="servo IDs, e.g. 1-12 or 1,2,5-8")
    p.add_argument("--baud", type=int, default=1_000_000, help="bit rate the servos are set to [bit/s]")
    p.add_argument("--return-delay-us", type=int, default=0, help="Return Delay Time of every servo [us]")
    p.add_argument("--wire-time", action="store_true", help="hold replies back by the bytes' time on the wire")
    args = p.parse_args(argv)
    if args.control_fd is not None:
        serve(args.control_fd)
        return 0
    chain = ServoChain({i: args.model for i in _parse_ids(args.ids)}, baud_rate=args.baud,
                       return_delay_us=args.return_delay_us, emulate_wire_time=args.wire_time, isolation="thread")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with chain:
        print(chain.device_path, flush=True)
        try:
            while not stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
