"""plumb-replay: play a recording onto a CAN bus as SENSOR_SAMPLE frames.

The angle of each row becomes a signed 24-bit ADC code,
code = floor(angle / lsb + 0.5) saturated to +-2^23 (the simulator's ADC,
and `plumb-hostsim offline --lsb-rad`), sent as SENSOR_SAMPLE with the
row's sequence number (mod 65536) at the recording's pace, or `--speed`
times faster. With `--to-candump FILE` the same traffic is written as a
candump -L log instead, which `canplayer -I FILE` replays.

Training targets (docs/calibration.md): `--targets` sends, before each
sample, TRAINING_TARGET frames with the same sequence number from the
recording's truth columns: all three components (`--targets`, `--targets
all`), or only alpha_r (`--targets alpha_r`: the reference of a
calibration stand, alpha_c and alpha_s coming from the board's own ekf
teacher); `--reference-rad A` sends the stand's known alpha_r A for every
sample instead of the column.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

from .recording import read_recording

ID_SENSOR_SAMPLE = 0x040
ID_TRAINING_TARGET = 0x0C0
ID_ESTIMATE_INFO = 0x220
CODE_MIN, CODE_MAX = -(1 << 23), (1 << 23) - 1


def quantise(angle: float, lsb: float) -> tuple[int, bool]:
    c = math.floor(angle / lsb + 0.5)
    if c > CODE_MAX:
        return CODE_MAX, True
    if c < CODE_MIN:
        return CODE_MIN, True
    return int(c), False


def sample_frame(node: int, seq: int, code: int) -> tuple[int, bytes]:
    data = (seq & 0xFFFF).to_bytes(2, "little") + (code & 0xFFFFFF).to_bytes(3, "little")
    return ID_SENSOR_SAMPLE + node, data


def target_frames(node: int, seq: int, truth, components=(0, 1, 2)) -> list[tuple[int, bytes]]:
    import struct
    out = []
    for comp in components:
        data = bytes([comp]) + (seq & 0xFFFF).to_bytes(2, "little") + b"\0" + \
            struct.pack("<f", float(truth[comp]))
        out.append((ID_TRAINING_TARGET + node, data))
    return out


def frames(rec, node: int, lsb: float, targets, loops: int | None,
           reference: float | None = None):
    """(time offset s, id, data) for every frame, looping `loops` times (None: forever).
    targets: None/False (none), True or "all" (the three truth columns), "alpha_r"
    (component 0 only: the truth column, or `reference` for every sample)."""
    if targets is True:
        targets = "all"
    comps = (0, 1, 2) if targets == "all" else (0,)
    if reference is not None and targets != "alpha_r":
        raise ValueError("a reference alpha_r goes with targets alpha_r only")
    n = len(rec.t)
    period = (rec.t[-1] - rec.t[0]) + rec.dt
    lap = 0
    seq = 0
    while loops is None or lap < loops:
        for i in range(n):
            t = rec.t[i] - rec.t[0] + lap * period
            if targets and (rec.truth is not None or reference is not None):
                truth = (reference, 0.0, 0.0) if reference is not None else rec.truth[i]
                for fid, data in target_frames(node, seq, truth, comps):
                    yield t, fid, data
            code, _ = quantise(float(rec.angle[i]), lsb)
            fid, data = sample_frame(node, seq, code)
            yield t, fid, data
            seq += 1
        lap += 1


def write_candump(path: str, it, channel: str, speed: float, start: float = 0.0) -> int:
    """candump -L lines '(TIME) IFACE ID#DATA'; returns the frame count."""
    n = 0
    with open(path, "w") as f:
        for t, fid, data in it:
            f.write(f"({start + t / speed:017.6f}) {channel} {fid:03X}#{data.hex().upper()}\n")
            n += 1
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="plumb-replay",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__.split("\n\n")[0].replace("\n", " ") + ".",
        epilog="examples:\n"
               "  plumb-replay data/demo.csv --can vcan0 --lsb-rad 1e-8\n"
               "  plumb-replay data/demo.csv --can vcan0 --speed 10 --wait-ack\n"
               "  plumb-replay data/demo.csv --to-candump demo.log && canplayer -I demo.log\n"
               "exit: 0 done, 1 bus error, 2 usage or input error")
    ap.add_argument("recording", help="recording CSV (t_s, angle_rad[, truth])")
    dest = ap.add_mutually_exclusive_group(required=True)
    dest.add_argument("--can", metavar="IFACE", help="SocketCAN interface to send on")
    dest.add_argument("--to-candump", metavar="FILE", help="write a candump -L log instead")
    ap.add_argument("--channel", default="vcan0", help="interface name written into the log "
                                                        "(with --to-candump; default vcan0)")
    ap.add_argument("--node", type=int, default=0, help="node number 0..15 (default 0)")
    ap.add_argument("--lsb-rad", type=float, default=1e-8,
                    help="ADC resolution, rad per code (default 1e-8; the simulator's "
                         "lsb_rad parameter must match)")
    ap.add_argument("--speed", type=float, default=1.0,
                    help="play X times faster than recorded (default 1)")
    ap.add_argument("--loop", action="store_true", help="repeat until interrupted")
    ap.add_argument("--targets", nargs="?", const="all", choices=["all", "alpha_r"],
                    default=None,
                    help="also send TRAINING_TARGET frames before each sample: all three truth "
                         "columns (all, the default), or alpha_r only (the calibration stand's "
                         "reference; the board's ekf teaches alpha_c, alpha_s)")
    ap.add_argument("--reference-rad", type=float, default=None, metavar="A",
                    help="with --targets alpha_r: send A (the stand's known alpha_r, rad) for "
                         "every sample instead of the true_alpha_r column")
    ap.add_argument("--wait-ack", action="store_true",
                    help="after each sample, wait for the simulator's ESTIMATE_INFO with its "
                         "sequence number (lock-step flow control; telemetry_divider 1)")
    ap.add_argument("--ack-timeout", type=float, default=2.0,
                    help="seconds to wait for each acknowledgement (default 2)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = ap.parse_args(argv)
    if not 0 <= a.node <= 15:
        ap.error("--node must be 0..15")
    if not (a.speed > 0 and math.isfinite(a.speed)):
        ap.error("--speed must be > 0")
    if not a.lsb_rad > 0:
        ap.error("--lsb-rad must be > 0")
    if a.reference_rad is not None:
        if a.targets is None:
            a.targets = "alpha_r"
        if a.targets != "alpha_r" or not math.isfinite(a.reference_rad):
            ap.error("--reference-rad goes with --targets alpha_r and must be finite")
    try:
        rec = read_recording(a.recording)
    except (OSError, ValueError) as e:
        print(f"plumb-replay: {e}", file=sys.stderr)
        return 2
    if a.targets and rec.truth is None and a.reference_rad is None:
        print(f"plumb-replay: {a.recording}: --targets needs the true_alpha_r, true_alpha_c, "
              f"true_alpha_s columns (or --targets alpha_r --reference-rad A)", file=sys.stderr)
        return 2
    sat = sum(quantise(float(x), a.lsb_rad)[1] for x in rec.angle)
    if sat:
        print(f"plumb-replay: warning: {sat} samples saturate the 24-bit range at "
              f"--lsb-rad {a.lsb_rad:g}", file=sys.stderr)
    loops = None if a.loop else 1
    if a.to_candump:
        if a.loop:
            ap.error("--loop cannot write a file")
        n = write_candump(a.to_candump, frames(rec, a.node, a.lsb_rad, a.targets, 1,
                                               a.reference_rad), a.channel, a.speed)
        print(f"plumb-replay: {n} frames written to {a.to_candump}", file=sys.stderr)
        return 0
    return send(a, rec, loops)


def send(a, rec, loops) -> int:
    import can
    try:
        bus = can.Bus(interface="socketcan", channel=a.can,
                      can_filters=[{"can_id": ID_ESTIMATE_INFO + a.node, "can_mask": 0x7FF}]
                      if a.wait_ack else [{"can_id": 0, "can_mask": 0x7FF, "extended": True}])
    except (OSError, can.CanError) as e:
        print(f"plumb-replay: cannot open CAN interface {a.can}: {e}", file=sys.stderr)
        return 1
    total = len(rec.t) if loops == 1 else None
    bar = None
    if not a.no_progress and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=total, unit="sample", file=sys.stderr)
    sent = 0
    t0 = time.perf_counter()
    try:
        for t, fid, data in frames(rec, a.node, a.lsb_rad, a.targets, loops, a.reference_rad):
            delay = t0 + t / a.speed - time.perf_counter()
            if delay > 0 and not a.wait_ack:
                time.sleep(delay)
            msg = can.Message(arbitration_id=fid, data=data, is_extended_id=False)
            for attempt in range(200):
                try:
                    bus.send(msg, timeout=0.5)
                    break
                except can.CanOperationError:
                    time.sleep(0.001)  # transmit queue full: wait, never drop
            else:
                raise can.CanError("transmit queue stays full")
            if fid == ID_SENSOR_SAMPLE + a.node:
                sent += 1
                if bar is not None:
                    bar.update(1)
                if a.wait_ack and not wait_ack(bus, (sent - 1) & 0xFFFF, a.ack_timeout):
                    print(f"plumb-replay: no ESTIMATE_INFO for sample {sent - 1} within "
                          f"{a.ack_timeout} s (is plumb-hostsim run --lockstep on {a.can}, "
                          f"node {a.node}?)", file=sys.stderr)
                    return 1
    except KeyboardInterrupt:
        pass
    except (OSError, can.CanError) as e:
        print(f"plumb-replay: CAN error on {a.can}: {e}", file=sys.stderr)
        return 1
    finally:
        if bar is not None:
            bar.close()
        bus.shutdown()
    print(f"plumb-replay: {sent} samples sent on {a.can} in {time.perf_counter() - t0:.2f} s",
          file=sys.stderr)
    return 0


def wait_ack(bus, seq: int, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return False
        m = bus.recv(timeout=left)
        if m is not None and len(m.data) >= 2 and int.from_bytes(m.data[0:2], "little") == seq:
            return True


if __name__ == "__main__":
    sys.exit(main())
