"""plumb-replay: play a recording onto a CAN bus as SENSOR_SAMPLE frames.

The angle of each row becomes a signed 24-bit ADC code,
code = floor(angle / lsb + 0.5) saturated to +-2^23 (the simulator's ADC,
and `plumb-hostsim offline --lsb-rad`), sent as SENSOR_SAMPLE with the
row's sequence number (mod 65536) at the recording's pace (python-can's
MessageSync), or `--speed` times faster, or in lock-step (`--wait-ack`).
The frames are packed by the DBC. Any bus the other tools take: --can,
--slcan (the board over its SLCAN link, or in QEMU), --link (plumb-link),
any python-can interface (-i/-c). With `--to-log FILE` the same traffic is
written to a log in the format its name asks for (python-can's Logger:
.log candump, .asc, .blf, .trc, .csv, .db); `--to-candump FILE` is a
candump -L log whatever its name, which `canplayer -I FILE` replays.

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
import functools
import math
import os
import sys
import time

from .busio import (DBC_PATH, EXIT_USAGE, BUS_HELP, ToolError, add_bus_args, bus_given, bus_name,
                    garbled_note, load_dbc, open_bus)
from .recording import read_recording

CODE_MIN, CODE_MAX = -(1 << 23), (1 << 23) - 1


def quantise(angle: float, lsb: float) -> tuple[int, bool]:
    c = math.floor(angle / lsb + 0.5)
    if c > CODE_MAX:
        return CODE_MAX, True
    if c < CODE_MIN:
        return CODE_MIN, True
    return int(c), False


@functools.lru_cache(maxsize=4)
def _messages(dbc: str):
    db = load_dbc(dbc)
    return tuple(db.get_message_by_name(n) for n in
                 ("SENSOR_SAMPLE", "TRAINING_TARGET", "ESTIMATE_INFO"))


def sample_frame(node: int, seq: int, code: int, dbc: str = DBC_PATH) -> tuple[int, bytes]:
    m = _messages(dbc)[0]
    return m.frame_id + node, m.encode({"seq": seq & 0xFFFF, "code": code})


def target_frames(node: int, seq: int, truth, components=(0, 1, 2),
                  dbc: str = DBC_PATH) -> list[tuple[int, bytes]]:
    m = _messages(dbc)[1]
    return [(m.frame_id + node, m.encode({"component": comp, "seq": seq & 0xFFFF,
                                           "value": float(truth[comp])}))
            for comp in components]


def frames(rec, node: int, lsb: float, targets, loops: int | None,
           reference: float | None = None, dbc: str = DBC_PATH):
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
                for fid, data in target_frames(node, seq, truth, comps, dbc):
                    yield t, fid, data
            code, _ = quantise(float(rec.angle[i]), lsb)
            fid, data = sample_frame(node, seq, code, dbc)
            yield t, fid, data
            seq += 1
        lap += 1


def messages(it, speed: float, start: float = 0.0, channel=None):
    """can.Message for each (t, id, data), timestamped start + t / speed."""
    import can
    for t, fid, data in it:
        yield can.Message(timestamp=float(start + t / speed), arbitration_id=fid, data=data,
                          is_extended_id=False, channel=channel)


def write_log(path: str, it, channel: str, speed: float, candump: bool = False) -> int:
    """The frames into a log file (python-can's writers); returns the count.
    candump: a candump -L log whatever the name (CanutilsLogWriter)."""
    import can
    n = 0
    if candump:
        writer = can.CanutilsLogWriter(path, channel=channel)
    else:
        try:
            writer = can.Logger(path, **({"channel": channel} if path.lower().endswith(".log")
                                         else {}))
        except ValueError as e:
            raise ToolError(f"{path}: {e} (known: .log .asc .blf .trc .csv .db)", EXIT_USAGE) from e
    try:
        for m in messages(it, speed, channel=channel):
            writer.on_message_received(m)
            n += 1
    finally:
        writer.stop()
    return n


EPILOG = BUS_HELP + """

examples:
  plumb-replay data/demo.csv --can vcan0 --lsb-rad 1e-8
  plumb-replay data/demo.csv --can vcan0 --speed 10 --wait-ack
  plumb-replay data/demo.csv --slcan socket://localhost:5555 --wait-ack   # the board in QEMU
  plumb-replay data/demo.csv --link --wait-ack                          # through plumb-link
  plumb-replay data/demo.csv -i virtual -c test
  plumb-replay data/demo.csv --to-log demo.blf
  plumb-replay data/demo.csv --to-candump demo.log && canplayer -I demo.log

exit: 0 done, 1 bus error (no acknowledgement with --wait-ack included),
2 usage or input error"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="plumb-replay",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__.split("\n\n")[0].replace("\n", " ") + ".",
        epilog=EPILOG)
    ap.add_argument("recording", help="recording CSV (t_s, angle_rad[, truth])")
    add_bus_args(ap, log=False, required=False)
    files = ap.add_mutually_exclusive_group()
    files.add_argument("--to-log", metavar="FILE",
                       help="write a log instead of sending, format by extension "
                            "(.log .asc .blf .trc .csv .db)")
    files.add_argument("--to-candump", metavar="FILE",
                       help="write a candump -L log instead of sending (any name)")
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
                    help="after each sample, wait for the node's ESTIMATE_INFO with its "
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
    to_file = a.to_log or a.to_candump
    if to_file and os.path.exists(to_file) and os.path.exists(a.recording) and \
            os.path.samefile(to_file, a.recording):
        ap.error(f"{to_file} is the recording itself: write the log elsewhere")
    # with a file, -c/--channel is the interface name written into it (as before)
    log_channel = getattr(a, "channel", None) or "vcan0"
    if to_file and (a.can or a.slcan or a.link or getattr(a, "interface", None)):
        ap.error("send on a bus or write a file, not both")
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
    try:
        if to_file:
            if a.loop:
                ap.error("--loop cannot write a file")
            n = write_log(to_file, frames(rec, a.node, a.lsb_rad, a.targets, 1, a.reference_rad,
                                          a.dbc), log_channel, a.speed, candump=bool(a.to_candump))
            print(f"plumb-replay: {n} frames written to {to_file}", file=sys.stderr)
            return 0
        if not bus_given(a) and not _configured():
            ap.error("give a bus (--can, --slcan, --link, -i/-c) or --to-log / --to-candump")
        return send(a, rec, loops)
    except ToolError as e:
        print(f"plumb-replay: {e}", file=sys.stderr)
        return e.code
    except OSError as e:
        print(f"plumb-replay: {e}", file=sys.stderr)
        return 1


def _configured() -> bool:
    """python-can's configuration names a bus."""
    import can
    try:
        return bool(can.util.load_config().get("interface"))
    except can.CanInterfaceNotImplementedError:
        return False


def send(a, rec, loops) -> int:
    import can
    info = _messages(a.dbc)[2].frame_id + a.node
    bus = open_bus(a, can_filters=[{"can_id": info, "can_mask": 0x7FF}] if a.wait_ack
                   else [{"can_id": 0, "can_mask": 0x7FF, "extended": True}])
    sample_id = _messages(a.dbc)[0].frame_id + a.node
    total = len(rec.t) if loops == 1 else None
    bar = None
    if not a.no_progress and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=total, unit="sample", file=sys.stderr)
    sent = 0
    t0 = time.perf_counter()
    it = messages(frames(rec, a.node, a.lsb_rad, a.targets, loops, a.reference_rad, a.dbc),
                  a.speed)
    if not a.wait_ack:  # at the recording's pace (lock-step: as fast as acknowledged)
        it = can.MessageSync(it, timestamps=True, gap=0.0, skip=3600.0)
    try:
        for msg in it:
            for attempt in range(200):
                try:
                    bus.send(msg, timeout=0.5)
                    break
                except can.CanOperationError:
                    time.sleep(0.001)  # transmit queue full: wait, never drop
            else:
                raise can.CanError("transmit queue stays full")
            if msg.arbitration_id == sample_id:
                sent += 1
                if bar is not None:
                    bar.update(1)
                if a.wait_ack and not wait_ack(bus, (sent - 1) & 0xFFFF, a.ack_timeout, _messages(a.dbc)[2]):
                    print(f"plumb-replay: no ESTIMATE_INFO for sample {sent - 1} within "
                          f"{a.ack_timeout} s (is plumb-hostsim run --lockstep on "
                          f"{bus_name(a)}, node {a.node}?){garbled_note(bus)}", file=sys.stderr)
                    return 1
    except KeyboardInterrupt:
        pass
    except (OSError, can.CanError) as e:
        print(f"plumb-replay: CAN error on {bus_name(a)}: {e}", file=sys.stderr)
        return 1
    finally:
        if bar is not None:
            bar.close()
        bus.shutdown()
    print(f"plumb-replay: {sent} samples sent on {bus_name(a)} in "
          f"{time.perf_counter() - t0:.2f} s{garbled_note(bus)}", file=sys.stderr)
    return 0


def wait_ack(bus, seq: int, timeout: float, info) -> bool:
    """The node's ESTIMATE_INFO (a cantools message) for sample seq within timeout s."""
    end = time.monotonic() + timeout
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return False
        m = bus.recv(timeout=left)
        if m is None or m.is_error_frame or m.is_remote_frame:
            continue
        try:
            if info.decode(bytes(m.data), decode_choices=False)["seq"] == seq:
                return True
        except Exception:  # not an ESTIMATE_INFO after all (a foreign frame on a shared link)
            continue


if __name__ == "__main__":
    sys.exit(main())
