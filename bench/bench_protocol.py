"""UDP protocol benchmark: encode and decode rates of :mod:`smores_cli.execution.link.protocol`.

Reported per message (a Wheel command, a State report, a 50-record Mocap
datagram) and per mode (no key; HMAC-SHA256 with a key): the datagram size,
and encode/decode rates in datagrams/s and MB/s (10^6 bytes of datagram per
second), each timed with :func:`time.perf_counter` over as many iterations
as fill about ``--seconds`` (0.5 s).  The budget the protocol needs: 40 Hz
of Wheel and State per module plus 100 Hz of Mocap, i.e. a few thousand
datagrams/s for a 100-module fleet.
"""

from __future__ import annotations

import argparse
import sys
import time

from smores_cli.core.geometry import Face
from smores_cli.execution.link.protocol import (
    Mocap,
    PoseRecord,
    State,
    Wheel,
    decode,
    encode,
)

KEY = b"bench-shared-key-0123456789abcdef"

MESSAGES = {
    "Wheel": ("7", Wheel(3.2, -1.6)),
    "State": ("7", State((0.1, -0.2, 0.0, 1.57), {Face.TOP}, {Face.TOP, Face.BOTTOM}, 7.4, 1234)),
    "Mocap (50 poses)": ("", Mocap(tuple(PoseRecord(str(i), 0.08 * i, -0.04 * i, 0.01 * i, 12.5)
                                        for i in range(50)))),
}


def rate(fn, seconds: float) -> float:
    """Calls of ``fn`` per second, timed over about ``seconds``."""
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    n = max(1, int(seconds / once))
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        wall = time.perf_counter() - t0
        if wall >= seconds * 0.8 or n >= 10 ** 8:
            return n / wall
        n = int(n * seconds / max(wall, 1e-6)) + 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.5, help="timing budget per measurement (s)")
    args = ap.parse_args(argv)
    print("| message | key | bytes | encode /s | encode MB/s | decode /s | decode MB/s |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, (module, body) in MESSAGES.items():
        for key in (None, KEY):
            data = encode(module, 1, body, key)
            assert type(decode(data, key).body) is type(body)
            enc = rate(lambda module=module, body=body, key=key: encode(module, 1, body, key), args.seconds)
            dec = rate(lambda data=data, key=key: decode(data, key), args.seconds)
            size = len(data)
            print(f"| {name} | {'HMAC' if key else 'none'} | {size} | {enc:,.0f} | {enc * size / 1e6:.1f} | "
                  f"{dec:,.0f} | {dec * size / 1e6:.1f} |")
    print()
    print(f"Python {sys.version.split()[0]}; MB = 10^6 bytes of whole datagrams.  A 50-pose Mocap is timed as one "
          "encode()/decode() (beyond the 1400-byte limit: mocap_datagrams sends it as 2 datagrams).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
