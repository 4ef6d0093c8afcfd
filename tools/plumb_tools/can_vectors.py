"""Shared CAN test vectors: frames encoded by cantools from tools/plumb.dbc.

    python -m plumb_tools.can_vectors tests/vectors/can_frames.txt

For every message (every page of a multiplexed one): all signals at their
minimum, all at their maximum, all zero, and three seeded random sets.
tests/unit/test_proto.c packs the same values with the generated C code and
compares the bytes, and unpacks the bytes and compares the values;
tools/tests/test_protocol.py decodes the C code's own encodings with
cantools.

Format: '#' comment lines; one vector per line:
    NAME FRAME_ID(hex) DLC DATA(hex) signal=value ...
Values are raw (as on the bus, before scaling): integers, or for float
signals the binary32 value written with 9 significant digits (exact).
"""
from __future__ import annotations

import random
import struct
import sys

import cantools

from .codegen import DBC
from .vectors import write_vector_file

F32_MAX = struct.unpack("<f", struct.pack("<I", 0x7F7FFFFF))[0]


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def raw_limits(sig):
    if sig.is_float:
        return -F32_MAX, F32_MAX
    if sig.is_signed:
        return -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    return 0, (1 << sig.length) - 1


def raw_range(sig):
    """The DBC's declared range in raw units, within the bit width."""
    lo, hi = raw_limits(sig)
    if sig.is_float:
        return lo, hi
    if sig.minimum is not None:
        lo = max(lo, int(round((sig.minimum - sig.offset) / sig.scale)))
    if sig.maximum is not None:
        hi = min(hi, int(round((sig.maximum - sig.offset) / sig.scale)))
    return lo, hi


def pages(msg):
    """[(page value or None, signals)] of a message."""
    mux = [s for s in msg.signals if s.is_multiplexer]
    if not mux:
        return [(None, list(msg.signals))]
    m = mux[0]
    ids = sorted({i for s in msg.signals for i in (s.multiplexer_ids or [])})
    # the signals each multiplexer value selects; of the values that select the
    # same set (RESPONSE: every refusal result selects reason), the first and
    # the last
    plain = [s for s in msg.signals if not s.is_multiplexer and not s.multiplexer_ids]
    sel = {i: tuple(s.name for s in msg.signals if s.multiplexer_ids and i in s.multiplexer_ids)
           for i in ids}
    keep = []
    for i in ids:
        same = [j for j in ids if sel[j] == sel[i]]
        if i in (same[0], same[-1]):
            keep.append(i)
    return [(i, [m] + plain + [s for s in msg.signals if s.multiplexer_ids and
                               i in s.multiplexer_ids]) for i in keep]


def vectors():
    db = cantools.database.load_file(DBC)
    rng = random.Random(20261213)
    out = []
    for msg in db.messages:
        for page, sigs in pages(msg):
            sets = []
            for kind in ("min", "max", "zero", "rand", "rand", "rand"):
                vals = {}
                for s in sigs:
                    if s.is_multiplexer:
                        vals[s.name] = page
                        continue
                    lo, hi = raw_range(s)
                    if kind == "min":
                        v = lo
                    elif kind == "max":
                        v = hi
                    elif kind == "zero":
                        v = 0.0 if s.is_float else 0
                    elif s.is_float:
                        v = f32(rng.choice([1.0, -1.0]) * 10 ** rng.uniform(-12, 6) * rng.random())
                    else:
                        v = rng.randint(lo, hi)
                    vals[s.name] = f32(v) if s.is_float else v
                sets.append(vals)
            for vals in sets:
                data = msg.encode(vals, scaling=False, strict=False)
                out.append((msg, data, vals))
    return out


def fmt_value(sig, v):
    return f"{v:.9g}" if sig.is_float else str(v)


def _lines():
    lines = ["# CAN frames encoded by cantools from tools/plumb.dbc. Regenerate with:",
             "#   python -m plumb_tools.can_vectors tests/vectors/can_frames.txt"]
    for msg, data, vals in vectors():
        sig = {s.name: s for s in msg.signals}
        fields = " ".join(f"{k}={fmt_value(sig[k], v)}" for k, v in vals.items())
        lines.append(f"{msg.name} {msg.frame_id:03x} {msg.length} {data.hex()} {fields}")
    return lines


def main(argv=None) -> int:
    return write_vector_file(argv, __doc__, _lines)


if __name__ == "__main__":
    sys.exit(main())
