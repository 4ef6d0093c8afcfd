#!/usr/bin/env python3
"""Write the seed corpora of tests/fuzz/ (run once; the files are committed).

    .venv/bin/python tests/fuzz/make_corpus.py [--hostsim build/host-release/plumb-hostsim]
                                               [--fuzz-build build/fuzz]

From real inputs: the bundled recording (data/demo.csv, cut short), frames
encoded with cantools from tools/plumb.dbc and the shared vectors
(tests/vectors/can_frames.txt), a configuration saved and a weights image
written by the node itself (SAVE_CONFIG, SAVE_WEIGHTS: fuzz_config's setup,
PLUMB_FUZZ_DUMP), weights images trained by `plumb-hostsim offline --train
--save-weights`, SLCAN lines of those frames, and a candump log written by
`plumb-replay --to-candump`. Each seed is wrapped in the harness's input
format (the first bytes choose a mode or a starting configuration, see the
comment at the top of each fuzz_<target>.c).
"""
from __future__ import annotations

import argparse
import os
import shutil
import struct
import subprocess
import sys
import tempfile

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
CORPUS = os.path.join(ROOT, "tests", "fuzz", "corpus")
sys.path.insert(0, os.path.join(ROOT, "tools"))

import cantools  # noqa: E402

DBC = cantools.database.load_file(os.path.join(ROOT, "tools", "plumb.dbc"))
NODE = 3


def put(target: str, name: str, data: bytes) -> None:
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def frame(name: str, **sig) -> tuple[int, bytes]:
    m = DBC.get_message_by_name(name)
    full = {s.name: 0 for s in m.signals}
    full.update(sig)
    return m.frame_id, bytes(m.encode(full, strict=False, padding=True))


def vectors() -> list[tuple[int, int, bytes]]:
    out = []
    with open(os.path.join(ROOT, "tests", "vectors", "can_frames.txt")) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            _, ident, dlc, data = line.split()[:4]
            out.append((int(ident, 16), int(dlc), bytes.fromhex(data)))
    return out


# ---- fuzz_csv ------------------------------------------------------------------

def csv_seeds():
    with open(os.path.join(ROOT, "data", "demo.csv"), newline="") as f:
        lines = f.read().splitlines(keepends=True)
    head = "".join(lines[:25]).encode()
    put("csv", "demo_head", b"\x00" + head)
    put("csv", "demo_crlf", b"\x00" + head.replace(b"\n", b"\r\n") + b"\r\n")
    put("csv", "demo_bom_blank_end", b"\x00\xef\xbb\xbf" + head + b"\n\n")
    rows = [ln.rstrip("\n").split(",") for ln in lines[1:25]]
    codes = "t_s,code\n" + "".join(f"{r[0]},{round(float(r[1]) / 1e-8)}\n" for r in rows)
    put("csv", "codes", b"\x00" + codes.encode())
    both = "other, t_s , angle_rad ,code\n" + "".join(
        f"x, {r[0]} , {r[1]} ,{round(float(r[1]) / 1e-8)}\n" for r in rows)
    put("csv", "spaces_extra_column", b"\x00" + both.encode())
    put("csv", "blank_inside", b"\x00" + "".join(lines[:5]).encode() + b"\n" + lines[5].encode())
    put("csv", "not_finite", b"\x00t_s,angle_rad\n0,nan\n0.001,inf\n")
    put("csv", "short_errbuf", b"\x04t_s\n0\n1\n")
    # mode 3: a well-formed recording described by bytes
    put("csv", "well_formed_codes_truth", b"\x03" + bytes([0x05, 0, 0, 40]) + bytes(range(256)) * 2)
    put("csv", "well_formed_crlf_spaces", b"\x03" + bytes([0x7a, 1, 2, 7]) + bytes(range(1, 200)))


# ---- fuzz_node -----------------------------------------------------------------

G_LSQ, G_ADALINE, G_ADALINE_Q31, G_EKF, G_KF_Q31 = range(5)
SEL = {"COMMAND": 0, "SENSOR_SAMPLE": 5, "TRAINING_TARGET": 7, "RESPONSE": 9, "STATUS": 10,
       "ESTIMATE": 11}


def raw(sel: int, dlc: int, data: bytes) -> bytes:
    """A frame op with its bytes as they are (sel | 0x80)."""
    return bytes([0, 0x80 | sel, dlc]) + data.ljust(8, b"\0")


def raw_id(ident: int, dlc: int, data: bytes) -> bytes:
    """A frame op with any 11-bit identifier (sel 13) and its bytes as they are."""
    return bytes([0, 0x80 | 13]) + struct.pack("<HB", ident, dlc) + data.ljust(8, b"\0")


def cmd(opcode: int, index: int = 0, value: float = 0.0, seq: int = 1) -> bytes:
    _, data = frame("COMMAND", cmd_seq=seq, opcode=opcode, index=index, value=value)
    return raw(SEL["COMMAND"], 8, data)


def sample(seq: int, code: int) -> bytes:
    _, data = frame("SENSOR_SAMPLE", seq=seq & 0xFFFF, code=code)
    return raw(SEL["SENSOR_SAMPLE"], 5, data)


def target(comp: int, seq: int, value: float) -> bytes:
    _, data = frame("TRAINING_TARGET", component=comp, seq=seq & 0xFFFF, value=value)
    return raw(SEL["TRAINING_TARGET"], 8, data)


POLL_100MS = bytes([0x03 | 0x04 | (3 << 3)])  # a main-loop pass 111 ms later
DRAIN = bytes([0x03])                          # passes until the job ends


def osc(n: int, hz: float = 2.0, amp: float = 2e-4, off: float = 2e-3):
    import math
    return [round((off + amp * math.cos(2 * math.pi * hz * i * 1e-3)) / 1e-8) for i in range(n)]


def node_seeds():
    # lsq: the plain commands, a redesign, samples, telemetry and status
    s = bytes([G_LSQ]) + cmd(10, 0, 1.5) + cmd(9) + b"".join(cmd(5, i, 0, i) for i in range(20))
    s += cmd(6, 3, 250.0) + DRAIN + b"".join(sample(i, c) for i, c in enumerate(osc(40)))
    s += POLL_100MS * 3
    put("node", "lsq_commands", s)
    # every estimator in turn
    s = bytes([G_LSQ]) + b"".join(cmd(1, 0, float(e), e) + DRAIN + sample(e, 1000 * e) for e in range(8))
    put("node", "select_each", s)
    # adaline: train on bus targets, stop, save, load, abort
    s = bytes([G_ADALINE | 64]) + cmd(3, 0, 0.0)
    for i, c in enumerate(osc(30, 10.0)):
        s += target(0, i, 2e-3) + target(1, i, 2e-4) + target(2, i, 0.0) + sample(i, c)
    s += cmd(4) + cmd(12) + DRAIN + cmd(13) + cmd(11) + cmd(3, 0, 1.0) + cmd(11) + POLL_100MS
    put("node", "adaline_train_save_load", s)
    # configuration store: save, change, load; the stored one at start
    s = bytes([G_LSQ | 32]) + cmd(8) + DRAIN + cmd(6, 1, 3.0) + DRAIN + cmd(7) + DRAIN + cmd(8) + DRAIN
    put("node", "config_save_load", s)
    # the shared vectors: every frame cantools encoded, as received
    s = bytes([G_EKF])
    for ident, dlc, data in vectors():
        name = DBC.get_message_by_frame_id(ident).name
        s += raw(SEL[name], dlc, data) if name in SEL else raw_id(ident + NODE, dlc, data)
    s += b"".join(sample(i, c) for i, c in enumerate(osc(60))) + POLL_100MS * 21
    put("node", "vectors_ekf", s)
    # refusals: wrong DLC, unknown opcode, bad index, out of range, on the board's budget
    s = bytes([G_KF_Q31 | 16]) + raw(0, 3, b"\x2a\x0a\x00") + raw(0, 0, b"") + cmd(99) + cmd(5, 200)
    s += cmd(6, 9, 2.0) + cmd(6, 3, 3.5) + cmd(1, 0, 8.0) + cmd(6, 3, 4096.0) + DRAIN
    s += cmd(1, 0, 5.0) + DRAIN + cmd(3, 0, 2.0) + cmd(12) + cmd(13)
    put("node", "refusals_budget", s)
    # mailbox samples (not lock-step), late periods
    s = bytes([G_ADALINE_Q31 | 8]) + b"".join(sample(i, c) + b"\x42\x00\x00" for i, c in enumerate(osc(20, 10.0)))
    s += b"\x62\x00\x00" * 5 + POLL_100MS
    put("node", "mailbox_q31", s)


# ---- fuzz_config ---------------------------------------------------------------

def config_seeds(fuzz_build: str, hostsim: str):
    work = tempfile.mkdtemp(prefix="plumb-corpus-")
    try:
        env = dict(os.environ, PLUMB_FUZZ_DUMP=work)
        probe = os.path.join(work, "probe")
        with open(probe, "wb") as f:
            f.write(b"\0\0\0")
        subprocess.run([os.path.join(fuzz_build, "fuzz_config"), "-runs=0", probe], env=env,
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(os.path.join(work, "saved_config.bin"), "rb") as f:
            saved = f.read()
        with open(os.path.join(work, "saved_weights_adaline.bin"), "rb") as f:
            node_w = f.read()
        images = {}
        for v in ("adaline", "adaline-q31"):
            out = os.path.join(work, f"w_{v}.bin")
            subprocess.run([hostsim, "offline", "--input", os.path.join(ROOT, "data", "demo.csv"),
                            "--output", os.path.join(work, "est.csv"), "--estimator", v,
                            "--omega-hz", "10", "--sigma", "1e-5", "--window", "50",
                            "--rate-hz", "1000", "--lsb-rad", "1e-8", "--train",
                            "--save-weights", out], check=True, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
            with open(out, "rb") as f:
                images[v] = f.read()
        with open(os.path.join(ROOT, "tests", "vectors", "weights_f32_k8.bin"), "rb") as f:
            k8 = f.read()
    finally:
        shutil.rmtree(work)
    assert len(saved) == 176, len(saved)
    # flags: bits 0..2 config mode, 3..5 weights mode, 6 q31 node, 7 boot; flags2; 1 = 176 bytes
    put("config", "saved_raw_f32", bytes([0x80, 0x00, 1]) + saved + images["adaline"])
    put("config", "saved_raw_q31", bytes([0x40, 0x00, 1]) + saved + images["adaline-q31"])
    put("config", "node_written", bytes([0x00, 0x80, 1]) + saved + node_w)
    put("config", "sealed_fields", bytes([0x01 | (2 << 3), 0x80, 1]) + saved + images["adaline"])
    put("config", "real_set_boot", bytes([0x82 | (2 << 3) | 0x40, 0x00, 1]) + saved + images["adaline-q31"])
    put("config", "damaged", bytes([0x03 | (3 << 3), 0x17, 1]) + saved + b"\x55" + images["adaline"])
    put("config", "old_count_format", bytes([0x05 | (4 << 3), 0x02, 1]) + saved + images["adaline"])
    put("config", "other_design_k8", bytes([0x00, 0x00, 1]) + saved + k8)
    put("config", "short_files", bytes([0x00, 0x00, 0, 12]) + saved[:12] + k8[:60])


# ---- fuzz_slcan ----------------------------------------------------------------

def slcan_line(ident: int, data: bytes) -> bytes:
    return b"t%03X%d%s\r" % (ident, len(data), data.hex().upper().encode())


def slcan_prefix(line: bytes = b"t0803AABBCC") -> bytes:
    # codec: frame id, dlc, 8 data bytes, big dlc, a line (len, bytes, 't' flag)
    codec = struct.pack("<HB", 0x123, 3) + bytes(range(8)) + b"\x09" + bytes([len(line)]) + line + b"\x00"
    # link: k (115200 baud, ms clock, default burst and headroom, bulk class), paced, paced_bytes, now
    link = bytes([0x00 | 0x20 | 0x40 | 0x80, 0x01, 66]) + struct.pack("<I", 0xFFFFFF00)
    return codec + link


def feed(b: bytes) -> bytes:
    """RX ops of up to 32 bytes each (op 0, count - 1 in the high bits)."""
    out = b""
    for i in range(0, len(b), 32):
        chunk = b[i:i + 32]
        out += bytes([(len(chunk) - 1) << 3]) + chunk
    return out


POLL = bytes([0x02 | (5 << 3)])
DRAIN_TX = bytes([0x04 | (31 << 3)])
TAKE = bytes([0x06])


def slcan_seeds():
    cmds = b"O\rV\rv\rN\rF\rS6\rs0314\r\rC\rL\r"
    put("slcan", "commands", slcan_prefix() + feed(cmds) + POLL + DRAIN_TX + TAKE)
    lines = b"O\r"
    for ident, dlc, data in vectors()[:40]:
        lines += slcan_line(ident + NODE, data[:dlc])
    put("slcan", "vector_frames", slcan_prefix() + feed(lines) + (POLL + DRAIN_TX + TAKE) * 8)
    bad = b"O\rt7FF9\rT12345678\rt12\rt0808112233445566778\r" + b"x" * 40 + b"\rt08a8aabbccddeeff0011\n"
    put("slcan", "malformed_overlong", slcan_prefix(b"t7ff8ffffffffffffffff") + feed(bad) + POLL * 3 + DRAIN_TX + TAKE)
    # sending telemetry while open, pacing of samples, an overrun, a traffic change
    _, est = frame("ESTIMATE", alpha_r=1e-3, accel=9.8e-3)
    send = bytes([0x03]) + struct.pack("<HB", 0x200 + NODE, 8) + est
    samples = b"".join(slcan_line(0x040 + NODE, frame("SENSOR_SAMPLE", seq=i, code=i * 100)[1])
                       for i in range(12))
    s = slcan_prefix() + feed(b"O\r") + POLL + send * 10 + feed(samples) + (POLL + DRAIN_TX + send) * 6
    s += bytes([0x05]) + feed(b"F\r") + POLL + bytes([0x07]) + struct.pack("<HHHHB", 0x200, 0x22F, 0x40, 0x4F, 30)
    s += (POLL + DRAIN_TX + TAKE) * 4
    put("slcan", "telemetry_paced", s)


# ---- candump logs (tests/fuzz/test_fuzz_readers.py) ----------------------------

def candump_seeds():
    work = tempfile.mkdtemp(prefix="plumb-corpus-")
    try:
        rec = os.path.join(work, "rec.csv")
        with open(os.path.join(ROOT, "data", "demo.csv")) as f:
            head = f.readlines()[:13]
        with open(rec, "w") as f:
            f.writelines(head)
        log = os.path.join(work, "replay.log")
        subprocess.run([sys.executable, "-m", "plumb_tools.replay", rec, "--to-candump", log,
                        "--speed", "1000", "--targets", "--no-progress"], check=True,
                       cwd=os.path.join(ROOT, "tools"), stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        with open(log, "rb") as f:
            replay = f.read()
    finally:
        shutil.rmtree(work)
    put("candump", "replay.log", replay)
    lines = []
    t = 1700000000.0
    for i, name in enumerate(["ESTIMATE", "OSC_STATE", "ESTIMATE_INFO", "STATUS", "HEARTBEAT"]):
        ident, data = frame(name, **({"valid": 1} if name == "ESTIMATE_INFO" else {}))
        lines.append(f"({t + i * 0.001:.6f}) vcan0 {ident:03X}#{data.hex().upper()}\n")
    lines.append(f"({t + 0.01:.6f}) vcan0 12345678#DEADBEEF\n")
    lines.append(f"({t + 0.011:.6f}) vcan0 123#R\n")
    put("candump", "telemetry.log", "".join(lines).encode())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hostsim", default=os.path.join(ROOT, "build", "host-release", "plumb-hostsim"))
    ap.add_argument("--fuzz-build", default=os.path.join(ROOT, "build", "fuzz"))
    a = ap.parse_args()
    csv_seeds()
    node_seeds()
    config_seeds(a.fuzz_build, a.hostsim)
    slcan_seeds()
    candump_seeds()
    for t in sorted(os.listdir(CORPUS)):
        files = os.listdir(os.path.join(CORPUS, t))
        size = sum(os.path.getsize(os.path.join(CORPUS, t, f)) for f in files)
        print(f"corpus/{t}: {len(files)} files, {size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
