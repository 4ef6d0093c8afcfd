"""plumb-cmd: one command to a plumb node, its answer in words.

Every verb first asks the node its protocol version (GET_VERSION), so a
silent node or a DBC that does not match the firmware is reported before
anything changes.

The verbs that change the node (set, select, reset, train..., save, load,
weights load) need its maintenance mode (docs/security.md): `--key KEY`
(or --key-file FILE, or $PLUMB_KEY) opens it with UNLOCK just before the
verb and closes it with LOCK right after; `unlock KEY` opens it and leaves
it open (60 s after the last privileged command), `lock` closes it.
"""
from __future__ import annotations

import argparse
import math
import os
import random
import re
import struct
import sys
import time

from . import paramspec
from .busio import (EXIT_MISMATCH, EXIT_SILENT, EXIT_USAGE, Protocol, ToolError, add_bus_args,
                    check_protocol, dbc_protocol, garbled_note, garbled_text, load_dbc,
                    open_bus)

REASON_SINCE = (1, 5)  # the protocol version whose RESPONSE carries a refusal's reason
RESULT_EXIT_BASE = 10  # exit code of a refusal = 10 + the RESPONSE result code (named in the DBC)
RESULT_EXIT_MAX = 125  # ... up to here (126.. mean "not executable", signals, to a shell)
EXIT_OTHER_RESULT = 9  # a refusal with a result the DBC does not name (or beyond the above)
EXIT_NOT_TRAINED, EXIT_STILL_TRAINING = 5, 6  # train status --wait
EXIT_ALARM = 7  # ping: the node answered, but health.py raised an alarm (node lost, no samples)

# What the calibration verbs need from the DBC (protocol 1.3,
# docs/calibration.md) is looked up by name, so against an older DBC these
# verbs say what is missing instead of sending an opcode the node does not know.
TRAIN_TEACHER = {"bus": 0, "ekf": 1}  # TRAIN_START value: where alpha_c, alpha_s come from
MODE_TRAINING = 2
# STATUS weights_state (the DBC's names) in words
WEIGHTS_WORDS = {"none": "none", "loaded": "loaded from storage", "trained": "trained, not saved",
                 "saved": "saved", "mismatch": "the stored image is for another design",
                 "corrupt": "the stored image is corrupt"}

# ---- the unlock key (docs/security.md) ----------------------------------------
KEY_BITS = 40
# The fixed device ID of the targets without one: the Linux simulator and the
# QEMU image (hal/include/hal/hal.h, "PLUMB-SIM"), so their default key.
SIM_UID = (0x4D554C50, 0x49532D42, 0x0000004D)
# The verbs that need the maintenance mode (the node answers LOCKED without it).
PRIVILEGED = {"select", "set", "reset", "train-start", "train-stop", "save", "load"}
PRIVILEGED_SUB = {("train", "start"), ("train", "stop"), ("train", "abort"), ("train", "save"),
                  ("weights", "load")}
_M64 = (1 << 64) - 1


def derive_key(uid, salt: bytes = b"") -> int:
    """The key the firmware derives from a 96-bit device ID (plumb_node_key_from_uid):
    the low 40 bits of FNV-1a 64 over b"plumb-unlock-1", the build's salt, one
    zero byte and the three ID words little-endian (uid[0], at 0x1FFF7A10,
    first), finished by splitmix64's mixer."""
    h = 0xCBF29CE484222325
    data = b"plumb-unlock-1" + salt + b"\0" + b"".join(w.to_bytes(4, "little") for w in uid)
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & _M64
    h ^= h >> 30
    h = (h * 0xBF58476D1CE4E5B9) & _M64
    h ^= h >> 27
    h = (h * 0x94D049BB133111EB) & _M64
    h ^= h >> 31
    return h & ((1 << KEY_BITS) - 1)


SIM_KEY = derive_key(SIM_UID)  # 2eb41fb5df: plumb-hostsim run without --key, the QEMU image


def parse_key(text: str, what: str = "key") -> int:
    """KEY: 1 to 10 hex digits (40 bits), optional 0x."""
    t = text.strip()
    t = t[2:] if t[:2].lower() == "0x" else t
    if not re.fullmatch(r"[0-9a-fA-F]{1,10}", t):
        raise ToolError(f"{what}: {text!r} is not a key (1 to 10 hex digits: 40 bits)", EXIT_USAGE)
    return int(t, 16)


def format_key(key: int) -> str:
    return f"{key:010x}"


def parse_uid(text: str) -> tuple[int, int, int]:
    """A device ID as the board's console prints it (XXXXXXXX-XXXXXXXX-XXXXXXXX,
    word 0 first) or as `openocd ... mdw 0x1FFF7A10 3` does (three words), or
    24 hex digits."""
    parts = [p for p in re.split(r"[\s,:\-]+", text.strip()) if p]
    parts = [p[2:] if p[:2].lower() == "0x" else p for p in parts]
    if len(parts) == 1 and re.fullmatch(r"[0-9a-fA-F]{24}", parts[0]):
        parts = [parts[0][i:i + 8] for i in (0, 8, 16)]
    if len(parts) == 4 and parts[0].lower().startswith("1fff7a1"):  # mdw's address first
        parts = parts[1:]
    if len(parts) != 3 or not all(re.fullmatch(r"[0-9a-fA-F]{1,8}", p) for p in parts):
        raise ToolError(f"key: {text!r} is not a device ID (three 32-bit words in hex, "
                        f"XXXXXXXX-XXXXXXXX-XXXXXXXX)", EXIT_USAGE)
    return tuple(int(p, 16) for p in parts)


def key_from_args(a) -> int | None:
    """--key, --key-file or $PLUMB_KEY (in that order), or None."""
    if a.key is not None:
        return parse_key(a.key, "--key")
    if a.key_file is not None:
        try:
            with open(a.key_file) as f:
                line = f.readline()
        except OSError as e:
            raise ToolError(f"--key-file {a.key_file}: {e.strerror}", EXIT_USAGE) from e
        return parse_key(line, f"--key-file {a.key_file}")
    env = os.environ.get("PLUMB_KEY")
    if env:
        return parse_key(env, "$PLUMB_KEY")
    return None


def needs_unlock(verb: str, rest: list[str]) -> bool:
    return verb in PRIVILEGED or (bool(rest) and (verb, rest[0]) in PRIVILEGED_SUB)


EPILOG = """verbs:
  ping [VALUE]             the node echoes VALUE; then its traffic is checked
                           (plumb_tools/health.py): no HEARTBEAT within 1.5 heartbeat
                           periods (1.5 s) is "node lost"; samples_received 0 in its
                           STATUS page 1 (waited for up to one cycle of the pages,
                           2.7 s, unless estimates show samples flow) is "no
                           samples"; mode FAULT "sensor fault"; an ekf estimate
                           beyond the linear model's interval (the last
                           ESTIMATE_INFO's out_of_range, protocol 1.6) "out of
                           range"; each alarm on stderr, exit 7 (a stalled count
                           needs two page-1 reports: plumb-monitor)
  version                  firmware and protocol version (checked against the DBC)
  scan [SECONDS]           the nodes on the bus (GET_VERSION to nodes 0..15, then 1.2 s or
                           SECONDS of listening): each with its firmware and protocol
                           version, state and uptime from its HEARTBEAT (--node unused);
                           exit 3 when none answers
  select ESTIMATOR         kf, lsq, adaline, kf-q31, lsq-q31, adaline-q31
  get NAME | get --all     a parameter (names as in the DBC: omega_hz, sigma, window, ...),
                           with its unit or enum name (omega_hz = 1 Hz, equilibrium = stable)
  set NAME VALUE           set a parameter: a number, or an enum name of the DBC (set
                           equilibrium unstable, set kf_form ode, set retune on); a
                           refusal says why (OUT_OF_RANGE: the parameter's range;
                           REJECTED: the node's reason, protocol 1.5)
  reset                    restart the selected estimator
  train-start, train-stop  ADALINE training on / off; the targets come as
                           TRAINING_TARGET frames (plumb-replay --targets)
  save, load               store / recall the configuration

calibration (docs/calibration.md):
  train start [ekf|bus]    start training: alpha_r from TRAINING_TARGET frames
                           (plumb-replay --targets alpha_r), alpha_c and alpha_s
                           from the ekf running beside it (ekf, the default), or
                           all three from the bus (bus: plumb-replay --targets)
  train stop               freeze the weights where they are
  train abort              stop and go back to the weights from before the start
  train status [--wait S]  progress: NLMS steps, samples within the stopping
                           tolerance, the current errors against it; --wait: until
                           training ends (exit 0 trained, 5 stopped untrained,
                           6 still training after S seconds)
  train save               store the frozen weights (the node's weights store;
                           refused while training); the new version is printed
  weights info [FILE]      version, checksum and state of the node's weights (none,
                           loaded from storage, trained not saved, saved; or why the
                           stored image was refused at start), or of a weights
                           image FILE (the simulator's --weights file)
  weights load             reload the stored weights (refused for another design)

maintenance mode (docs/security.md): select, set, reset, train-start/stop,
save, load, train start/stop/abort/save and weights load are refused (LOCKED,
exit 17) unless the node's maintenance mode is open:
  --key KEY VERB ...       UNLOCK with KEY, the verb, then LOCK (also
                           --key-file FILE, or $PLUMB_KEY: not on the command
                           line, where other users of the machine see it)
  unlock KEY               open it; it stays open until lock, a reset, or 60 s
                           after the last command that needed it
  lock                     close it
  key UID [--salt S]       the key a board derives from its device ID (printed
                           on its console at start; openocd: mdw 0x1FFF7A10 3),
                           computed here, nothing sent; S: the build's
                           PLUMB_KEY_SALT, if it had one
  The simulator (plumb-hostsim run without --key) and the QEMU image have the
  key 2eb41fb5df. Every key sent can be read by anyone on the bus: unlock
  briefly, on a bus you control.

exit status: 0 done; 1 bus error (interface missing or down, port absent,
SLCAN link lost); 2 usage (also: a value that is not a number or outside the
DBC's range of COMMAND value, refused before anything is sent; a calibration
verb whose opcode or STATUS page this DBC does not have); 3 node silent (no
RESPONSE within --timeout; garbled SLCAN lines are skipped and counted, on
stderr); 4 protocol mismatch (the firmware's protocol major version differs
from the DBC's, or its GET_VERSION answer is no version); 5, 6 train status
--wait (above); 7 ping answered but with an alarm (node lost, no samples,
sensor fault, out of range, a reset by watchdog/fault: above); 9 a refusal with a result the DBC does not name (the number
is in the message); 10 + the RESPONSE result on a refusal: 11 UNKNOWN_OPCODE,
12 BAD_INDEX, 13 OUT_OF_RANGE, 14 BAD_DLC, 15 REJECTED, 16 STORAGE_ERROR,
17 LOCKED (no --key), 18 RATE_LIMITED (UNLOCK refused for a while after wrong
keys: the seconds left are in the message), 19 BAD_KEY.
130 interrupted (Ctrl-C). Answers that are not finite (NaN, inf) are printed as
such.

examples:
  plumb-cmd --can vcan0 version
  plumb-cmd --can vcan0 --node 2 set window 500
  plumb-cmd --can vcan0 select kf-q31
  plumb-cmd --slcan socket://127.0.0.1:5555 get --all
  plumb-cmd --can vcan0 train start ekf && plumb-cmd --can vcan0 train status --wait 600
  plumb-cmd --can vcan0 train save && plumb-cmd --can vcan0 weights info
  plumb-cmd --can vcan0 --key-file ~/.plumb-key set window 500
  plumb-cmd key 0040002B-3235510B-38383732
"""


class Node:
    def __init__(self, bus, proto: Protocol, timeout: float):
        self.bus, self.p, self.timeout = bus, proto, timeout
        self.seq = random.randrange(256)
        self.ops = {v: k for k, v in proto.choices("COMMAND", "opcode").items()}
        self.results = proto.choices("RESPONSE", "result")
        self.params = {v: k for k, v in proto.choices("COMMAND", "index").items()}
        self.specs = param_specs(proto)  # units, ranges, enum names (the DBC's)
        self.reasons = _reasons(proto)
        self.fw = None  # the last FW_VERSION seen (the node sends it just before its RESPONSE)
        self.proto = None  # the node's protocol version (major, minor), once asked
        self.reason = None  # the last RESPONSE's reason (a refusal, protocol 1.5 on), or None

    def command(self, op: str, index: int = 0, value: float = 0.0) -> tuple[int, float]:
        self.seq = (self.seq + 1) & 0xFF
        msg = encode_command(self.p, op, self.seq, self.ops[op], index, value)
        return self._exchange(op, msg)

    def unlock(self, key: int) -> tuple[int, float]:
        """UNLOCK with `key`: its 40 bits in the index byte (32..39) and the
        value's four bytes (0..31) as they are, not a float (docs/protocol.md)."""
        op = self.op("UNLOCK", "unlock")
        self.seq = (self.seq + 1) & 0xFF
        msg = encode_command(self.p, op, self.seq, self.ops[op], (key >> 32) & 0xFF, 0.0)
        # the value's four bytes are the key's bits 0..31 as they are: written
        # into the DBC's place of COMMAND value, not converted as a float (a
        # float32 signalling NaN would come back quietened)
        sig = self.p.db.get_message_by_name("COMMAND").get_signal_by_name("value")
        assert sig.byte_order == "little_endian" and sig.start % 8 == 0 and sig.length == 32
        at = sig.start // 8
        data = bytearray(msg.data)
        data[at:at + 4] = (key & 0xFFFFFFFF).to_bytes(4, "little")
        msg.data = data
        return self._exchange(op, msg)

    def _exchange(self, op: str, msg) -> tuple[int, float]:
        self.bus.send(msg)
        deadline = time.monotonic() + self.timeout
        rid, vid = self.p.id("RESPONSE"), self.p.id("FW_VERSION")
        while (left := deadline - time.monotonic()) > 0:
            m = self.bus.recv(min(left, 0.1))
            if m is None or m.arbitration_id not in (rid, vid):
                continue
            d = self.p.decode(m)  # None: not a frame of the DBC's length
            if d is None:
                continue
            if m.arbitration_id == vid:
                self.fw = d.signals
            elif d.signals["cmd_seq"] == self.seq:
                self.reason = int(d.signals["reason"]) if "reason" in d.signals else None
                return int(d.signals["result"]), float(d.signals["value"])
        raise ToolError(f"node {self.p.node} silent: no RESPONSE to {op} within "
                        f"{self.timeout:g} s{garbled_note(self.bus)}", EXIT_SILENT)

    def version(self) -> dict:
        self.fw = None
        res, value = self.command("GET_VERSION")
        if not (math.isfinite(value) and value == int(value) and 0 <= value <= 0xFFFF):
            raise ToolError(f"node {self.p.node} answered GET_VERSION with {f32_text(value)}, not a "
                            f"protocol version (major * 256 + minor)", EXIT_MISMATCH)
        major, minor = int(value) // 256, int(value) % 256
        self.proto = (major, minor)
        return {"result": res, "proto": (major, minor), "fw": self.fw}

    def why(self, res: int) -> str:
        """A refusal in words: the result, and the reason when the node gives
        one (protocol 1.5 on; a 1.4 node echoed the index in its place)."""
        words = result_words(self.results, res)
        r = self.reason
        if r and self.proto is not None and self.proto >= REASON_SINCE and self.reasons:
            name, text = self.reasons.get(r, (f"reason {r}", "not named in the DBC"))
            words += f": {text} ({name})" if text else f" ({name})"
        return words

    def op(self, name: str, verb: str) -> str:
        """`name` if the DBC has that opcode, else a usage error naming the hook."""
        if name not in self.ops:
            where = "maintenance mode, docs/security.md" if name in ("UNLOCK", "LOCK") else \
                "calibration hooks, docs/calibration.md"
            raise ToolError(f"{verb}: this DBC has no opcode {name} (the node's {where}, "
                            f"are not in this protocol version)", EXIT_USAGE)
        return name

    def status(self, seconds: float, need=()) -> dict:
        """Listen to STATUS (every page seen: its signals merged) and
        ESTIMATE_INFO (the last one's flags, under 'info'): until every signal
        in `need` was seen (and an ESTIMATE_INFO, if one came by then), at
        most `seconds`."""
        sid, iid = self.p.id("STATUS"), self.p.id("ESTIMATE_INFO")
        got: dict = {"pages": set()}
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            if need and all(k in got for k in need):
                break
            m = self.bus.recv(min(left, 0.1))
            if m is None or m.arbitration_id not in (sid, iid):
                continue
            d = self.p.decode(m)
            if d is None:
                continue
            if m.arbitration_id == iid:
                got["info"] = d.signals
            else:
                got["pages"].add(int(d.signals.get("page", -1)))
                got.update({k: v for k, v in d.signals.items() if k != "page"})
        return got

    def param_index(self, name: str) -> int:
        if name not in self.params:
            raise ToolError(f"unknown parameter {name!r}; parameters: {', '.join(self.params)}",
                            EXIT_USAGE)
        return self.params[name]


def param_specs(proto: Protocol) -> dict:
    """{name: paramspec.Param} from the DBC; {} for a DBC without them (before 1.5)."""
    got = getattr(proto.db, "_plumb_param_specs", None)
    if got is None:
        try:
            got = paramspec.by_name(proto.db)
        except (paramspec.SpecError, KeyError, AttributeError):
            got = {}
        proto.db._plumb_param_specs = got  # parsed once per DBC
    return got


def _reasons(proto: Protocol) -> dict:
    try:
        return paramspec.reasons(proto.db)
    except (KeyError, AttributeError):
        return {}


def param_value(proto: Protocol, name: str, text: str) -> float:
    """SET_PARAM's value from the command line: a number, or one of the
    parameter's enum names (the DBC's); anything else a usage error that
    lists the names."""
    if _is_number(text):
        return float(text)
    spec = param_specs(proto).get(name)
    if spec is not None and spec.enum:
        ids = {v: k for k, v in spec.enum.items()}
        if text in ids:
            return float(ids[text])
        names = ", ".join(f"{v} ({k})" for k, v in sorted(spec.enum.items()))
        raise ToolError(f"set {name}: {text!r} is neither a number nor a name of {name}; "
                        f"names: {names}", EXIT_USAGE)
    if name == "estimator":
        return float(_estimator_id(proto, text))
    return _number(f"set {name}", text)


def range_words(node: "Node", name: str) -> str:
    """'; mu takes 0 < mu < 2' for an OUT_OF_RANGE (the DBC's range), or ''."""
    spec = node.specs.get(name)
    if spec is None:
        return ""
    unit = f" ({spec.unit})" if spec.unit else ""
    words = spec.range_words()
    if re.search(r"\b[A-Z][A-Z0-9_]{3,}\b", words) and spec.valid:
        words = spec.valid  # a bound the firmware defines (PLUMB_MAX_WINDOW): the DBC's words
    return f"; {name} takes {words}{unit}"


def encode_command(proto: Protocol, what: str, seq: int, opcode: int, index: int, value: float):
    """The COMMAND frame, encoded by cantools with its range checks: a value
    outside the DBC's range of COMMAND value is a usage error naming that
    range (nothing is sent)."""
    import cantools
    try:
        return proto.encode("COMMAND", cmd_seq=seq, opcode=opcode, index=index, value=value)
    except cantools.database.EncodeError as e:
        sig = proto.db.get_message_by_name("COMMAND").get_signal_by_name("value")
        raise ToolError(f"{what}: outside {sig.minimum:g} .. {sig.maximum:g}, the DBC's range of "
                        f"COMMAND value; nothing sent", EXIT_USAGE) from e


def check_value(proto: Protocol, what: str, value: float) -> None:
    """Refuse, before the bus is opened, a value the COMMAND frame cannot carry."""
    encode_command(proto, what, 0, 0, 0, value)


def refusal_exit(results: dict, res: int) -> int:
    """The exit code of a refusal: 10 + a result the DBC names, else 9."""
    if res in results and RESULT_EXIT_BASE + res <= RESULT_EXIT_MAX:
        return RESULT_EXIT_BASE + res
    return EXIT_OTHER_RESULT


def result_words(results: dict, res: int) -> str:
    return results.get(res, f"result {res} (not named in the DBC)")


def unlock_words(results: dict, res: int, value: float) -> str:
    """An UNLOCK's answer in words."""
    name = results.get(res)
    secs = _count(value)
    if name == "OK":
        return f"maintenance mode open ({secs} s after the last command that needs it)"
    if name == "RATE_LIMITED":
        return (f"RATE_LIMITED: wrong keys came before; UNLOCK is refused unchecked for "
                f"{secs} s more")
    if name == "BAD_KEY":
        more = f"; UNLOCK now refused for {secs} s" if math.isfinite(value) and value > 0 else ""
        return f"BAD_KEY: not this node's key{more}"
    return result_words(results, res)


def locked_hint(results: dict, res: int) -> str:
    return (" (the node's maintenance mode is closed: give --key KEY, or plumb-cmd unlock KEY "
            "first; docs/security.md)") if results.get(res) == "LOCKED" else ""


def _number(what: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ToolError(f"{what}: {text!r} is not a number", EXIT_USAGE) from None


def _count(v: float) -> str:
    """A count or version from a float answer (NaN, inf, fractions as they are)."""
    return str(int(v)) if math.isfinite(v) and v == int(v) else f32_text(v)


def _estimator_id(proto: Protocol, name: str) -> int:
    est = {v: k for k, v in proto.choices("ESTIMATE_INFO", "estimator").items()}
    if name not in est:
        raise ToolError(f"unknown estimator {name!r}; estimators: {', '.join(est)}", EXIT_USAGE)
    return est[name]


def _fmt(v: float) -> str:
    return f32_text(v)


def f32_text(v: float) -> str:
    """busio.fmt32 without numpy (its import costs a tenth of a second of
    every call): a float32 in the shortest form that reads back the same,
    positional for 1e-4 <= |x| < 1e6, else scientific, as numpy prints it."""
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    try:
        x = struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:  # beyond float32: what the wire would carry
        return "inf" if v > 0 else "-inf"
    if x == 0:
        return "-0" if math.copysign(1.0, x) < 0 else "0"
    for p in range(1, 10):
        t = f"{x:.{p - 1}e}"
        if struct.unpack("<f", struct.pack("<f", float(t)))[0] == x:
            break
    mant, e = t.split("e")
    digits = mant.replace(".", "").lstrip("-").rstrip("0") or "0"
    exp = int(e)
    if 1e-4 <= abs(x) < 1e6:
        if exp >= 0:
            ip, fp = digits[:exp + 1].ljust(exp + 1, "0"), digits[exp + 1:]
        else:
            ip, fp = "0", "0" * (-exp - 1) + digits
        text = ip + ("." + fp if fp else "")
    else:
        text = digits[0] + ("." + digits[1:] if len(digits) > 1 else "") + \
            f"e{'+' if exp >= 0 else '-'}{abs(exp):02d}"
    return ("-" if x < 0 else "") + text


def run(a) -> int:
    db = load_dbc(a.dbc)
    proto = Protocol(db, a.node)
    verb, rest = a.verb, a.args
    nargs = {"ping": (0, 1), "version": (0, 0), "select": (1, 1), "get": (1, 1), "set": (2, 2),
             "reset": (0, 0), "train-start": (0, 0), "train-stop": (0, 0), "save": (0, 0),
             "load": (0, 0), "train": (1, 3), "weights": (1, 2), "unlock": (1, 1),
             "lock": (0, 0), "key": (1, 3), "scan": (0, 1)}
    if verb not in nargs:
        raise ToolError(f"unknown verb {verb!r} (plumb-cmd --help lists them)", EXIT_USAGE)
    lo, hi = nargs[verb]
    if not lo <= len(rest) <= hi:
        raise ToolError(f"{verb}: wrong number of arguments (plumb-cmd --help)", EXIT_USAGE)
    if verb == "weights" and rest[0] == "info" and len(rest) == 2:
        return _weights_file(rest[1])
    if verb == "key":
        return _key_verb(rest)
    if verb == "scan":
        return _scan_verb(a, db, rest)
    key = key_from_args(a) if needs_unlock(verb, rest) else None
    if verb == "unlock":
        key = parse_key(rest[0], "unlock")
    a.unlock_key = key
    if verb in ("train", "weights"):
        _check_calibration_args(verb, rest)
    value = None
    if verb == "ping":
        value = _number("ping", rest[0]) if rest else 1.0
        check_value(proto, f"ping {rest[0] if rest else ''}".strip(), value)
    elif verb == "set":
        value = param_value(proto, rest[0], rest[1])
        check_value(proto, f"set {rest[0]} {rest[1]}", value)
    bus = open_bus(a, required=True)
    ok = False
    try:
        rc = _run_on_node(a, bus, db, proto, verb, rest, value)
        ok = True
        return rc
    finally:
        if ok and getattr(bus, "garbled", 0):
            print(f"plumb-cmd: warning: {garbled_text(bus)}", file=sys.stderr)
        bus.shutdown()


def _run_on_node(a, bus, db, proto: Protocol, verb: str, rest: list[str], value) -> int:
    node = Node(bus, proto, a.timeout)
    v = node.version()
    check_protocol(db, *v["proto"])
    if verb == "version":
        fw = v["fw"]
        fws = f"{fw['fw_major']}.{fw['fw_minor']}.{fw['fw_patch']}" if fw else "?"
        want = ".".join(map(str, dbc_protocol(db)))
        print(f"node {a.node}: firmware {fws}, protocol {v['proto'][0]}.{v['proto'][1]} "
              f"(DBC: {want})")
        return 0
    if verb in ("unlock", "lock"):
        if verb == "unlock":
            res, got = node.unlock(a.unlock_key)
            words = unlock_words(node.results, res, got)
        else:
            res, got = node.command(node.op("LOCK", "lock"))
            words = "maintenance mode closed" if res == 0 else result_words(node.results, res)
        if res == 0:
            print(f"node {a.node}: ok: {verb}: {words}")
            return 0
        print(f"node {a.node}: refused: {verb}: {words}", file=sys.stderr)
        return refusal_exit(node.results, res)
    if a.unlock_key is not None:  # --key: open the mode for this verb only
        res, got = node.unlock(a.unlock_key)
        if res != 0:
            print(f"node {a.node}: refused: unlock (--key) before {' '.join([verb, *rest])}: "
                  f"{unlock_words(node.results, res, got)}; nothing else sent", file=sys.stderr)
            return refusal_exit(node.results, res)
        try:
            rc = _verb(a, node, proto, verb, rest, value)
            if rc == 0 and verb == "set" and rest[0] == "node":  # it answers on its new number now
                node.p = Protocol(proto.db, int(value))
            return rc
        finally:
            try:
                node.command("LOCK")  # close it again at once, whatever the verb did
            except ToolError as e:
                print(f"plumb-cmd: warning: LOCK after {verb}: {e} (it closes by itself "
                      f"60 s after the last command)", file=sys.stderr)
    return _verb(a, node, proto, verb, rest, value)


def _verb(a, node: Node, proto: Protocol, verb: str, rest: list[str], value) -> int:
    if verb in ("train", "weights"):
        return _calibration(a, node, proto, verb, rest)
    if verb == "ping":
        res, got = node.command("PING", 0, value)
        op_desc = f"ping {_fmt(value)} -> {_fmt(got)}"
        if res == 0:
            print(f"node {a.node}: ok: {op_desc}", flush=True)
            return _ping_alarms(a, node)
    elif verb == "select":
        res, got = node.command("SELECT_ESTIMATOR", 0, _estimator_id(proto, rest[0]))
        op_desc = f"estimator {rest[0]}"
    elif verb == "get":
        if rest[0] == "--all":
            worst = 0
            for name, idx in node.params.items():
                res, got = node.command("GET_PARAM", idx)
                print(f"{name} = {_show(proto, name, got)}" if res == 0
                      else f"{name}: {node.why(res)}")
                worst = worst or res
            return refusal_exit(node.results, worst) if worst else 0
        res, got = node.command("GET_PARAM", node.param_index(rest[0]))
        op_desc = f"{rest[0]} = {_show(proto, rest[0], got)}"
    elif verb == "set":
        name = rest[0]
        idx = node.param_index(name)
        res, got = node.command("SET_PARAM", idx, value)
        op_desc = f"{name} = {_show(proto, name, got)}"
    else:
        op = {"reset": "RESET", "train-start": "TRAIN_START", "train-stop": "TRAIN_STOP",
              "save": "SAVE_CONFIG", "load": "LOAD_CONFIG"}[verb]
        res, got = node.command(op)
        op_desc = verb
    if res == 0:
        print(f"node {a.node}: ok: {op_desc}")
        return 0
    why = node.why(res)
    if verb == "set" and node.results.get(res) == "OUT_OF_RANGE":
        why += range_words(node, rest[0])
    extra = f" (the value now in force: {_show(proto, rest[0], got)})" if verb == "set" else ""
    print(f"node {a.node}: refused: {' '.join([verb, *rest])}: {why}{extra}"
          f"{locked_hint(node.results, res)}", file=sys.stderr)
    return refusal_exit(node.results, res)


PING_LISTEN_PERIODS = 1.5  # ping: heartbeat periods of traffic checked after the answer


def _ping_alarms(a, node: Node) -> int:
    """After a ping's answer: up to PING_LISTEN_PERIODS heartbeat periods of
    the node's frames through health.py (ending early once a HEARTBEAT and
    samples were seen, and an estimate's ESTIMATE_INFO unless none flow);
    each alarm on stderr, EXIT_ALARM if any. Times are
    when frames arrive here (monotonic), whatever clock the bus stamps."""
    from .busio import Decoded
    from .health import HEARTBEAT_PERIOD_S, STATUS_PAGES, STATUS_PERIOD_S, Health
    window = PING_LISTEN_PERIODS * HEARTBEAT_PERIOD_S
    start = time.monotonic()
    h = Health(since=start)
    # a node heard but with nothing said of samples yet: on to its STATUS page 1
    # (once per cycle of the pages, 2.4 s), which says how many it received
    longest = max(window, STATUS_PAGES * STATUS_PERIOD_S + 0.3)
    while (left := start + (longest if h.heard_heartbeat() else window) - time.monotonic()) > 0:
        m = node.bus.recv(min(left, 0.1))
        if m is None:
            continue
        d = node.p.decode(m)  # None: another node's, or not a frame of the DBC
        if d is None:
            continue
        h.feed(Decoded(d.name, d.signals, time.monotonic()))
        if h.heard_heartbeat() and h.samples_known() and h.estimate_known():
            break
    alarms = h.alarms(time.monotonic(), lost_periods=PING_LISTEN_PERIODS)
    for al in alarms:
        print(f"node {a.node}: alarm: {al}", file=sys.stderr)
    return EXIT_ALARM if alarms else 0


def _scan_verb(a, db, rest: list[str]) -> int:
    """scan [SECONDS]: every node present, with its versions (plumb_tools/scan.py)."""
    from . import scan
    seconds = _number("scan", rest[0]) if rest else 1.2
    if not (math.isfinite(seconds) and 0 < seconds <= 60):
        raise ToolError("scan: SECONDS must be > 0 and at most 60", EXIT_USAGE)
    bus = open_bus(a, required=True)
    try:
        found = scan.scan(bus, db, seconds)
    finally:
        bus.shutdown()
    names = scan.state_names(db)
    for n in found:
        print(n.words(names))
    if not found:
        print(f"plumb-cmd: no plumb node answered within {seconds:g} s{garbled_note(bus)}",
              file=sys.stderr)
        return EXIT_SILENT
    return 0


def _key_verb(rest: list[str]) -> int:
    """key UID [--salt S]: the derived key, computed here (nothing sent)."""
    salt = b""
    if len(rest) > 1:
        if rest[1] != "--salt" or len(rest) != 3:
            raise ToolError("key: the only option is --salt S (plumb-cmd --help)", EXIT_USAGE)
        salt = rest[2].encode()
    uid = parse_uid(rest[0])
    text = "-".join(f"{w:08X}" for w in uid)
    print(f"device {text}: key {format_key(derive_key(uid, salt))}"
          + (" (salted)" if salt else ""))
    return 0


# ---- calibration verbs -------------------------------------------------------

_CALIB = {"train": {"start": (0, 1), "stop": (0, 0), "abort": (0, 0), "status": (0, 2),
                    "save": (0, 0)},
          "weights": {"info": (0, 1), "load": (0, 0)}}


def _check_calibration_args(verb: str, rest: list[str]) -> None:
    sub = rest[0]
    if sub not in _CALIB[verb]:
        raise ToolError(f"{verb}: unknown {verb} verb {sub!r}; {verb} verbs: "
                        f"{', '.join(_CALIB[verb])}", EXIT_USAGE)
    lo, hi = _CALIB[verb][sub]
    if not lo <= len(rest) - 1 <= hi:
        raise ToolError(f"{verb} {sub}: wrong number of arguments (plumb-cmd --help)", EXIT_USAGE)
    if verb == "train" and sub == "start" and len(rest) == 2 and rest[1] not in TRAIN_TEACHER:
        raise ToolError(f"train start: teacher {rest[1]!r}; teachers: {', '.join(TRAIN_TEACHER)}",
                        EXIT_USAGE)
    if verb == "train" and sub == "status" and len(rest) > 1:
        if rest[1] != "--wait" or len(rest) != 3 or not _is_number(rest[2]) or float(rest[2]) <= 0:
            raise ToolError("train status: the only option is --wait SECONDS (> 0)", EXIT_USAGE)


def _weights_file(path: str) -> int:
    from .weights import WeightsError, read
    try:
        w = read(path)
    except OSError as e:
        raise ToolError(f"{path}: {e.strerror}", EXIT_USAGE) from e
    except WeightsError as e:
        print(f"plumb-cmd: refused: {e}", file=sys.stderr)
        return EXIT_USAGE
    print(f"{path}: {w.describe()}")
    return 0


_STATUS_TIME = None  # --status-time


def _status_seconds(proto: Protocol) -> float:
    """--status-time, or long enough for one and a half cycles of STATUS pages
    (100 ms each)."""
    if _STATUS_TIME is not None:
        return _STATUS_TIME
    return 0.1 * max(len(proto.choices("STATUS", "page")), 12) * 1.5 + 0.3


def _need_signals(proto: Protocol, what: str, names: list[str]) -> None:
    have = {sig.name for sig in proto.db.get_message_by_name("STATUS").signals}
    missing = [n for n in names if n not in have]
    if missing:
        raise ToolError(f"{what}: this DBC's STATUS has no {', '.join(missing)} (the node's "
                        f"calibration hooks, docs/calibration.md, are not in this protocol "
                        f"version)", EXIT_USAGE)


TRAIN_SIGNALS = ["train_updates", "train_within", "train_err_r", "train_err_c", "train_err_s",
                 "train_state"]
WEIGHTS_SIGNALS = ["weights_version", "weights_state", "weights_crc"]


def _train_words(node: Node, st: dict, tol, hold) -> str:
    mode = node.p.choices("STATUS", "mode").get(int(st.get("mode", -1)), "?")
    est = node.p.choices("ESTIMATE_INFO", "estimator")
    info = st.get("info") or {}
    s = f"mode {mode}"
    if info:
        s += f", estimator {est.get(int(info['estimator']), '?')}"
        s += ", trained" if info.get("trained") else ""
    if "train_state" in st:
        s += f", training {node.p.choices('STATUS', 'train_state').get(int(st['train_state']), '?')}"
    if "train_updates" in st:
        s += f"; {int(st['train_updates'])} steps"
        s += f", {int(st['train_within'])}" + (f"/{_count(hold)}" if hold else "") + \
            " samples within tolerance"
        s += "; |error| alpha_r {}, alpha_c {}, alpha_s {} rad".format(
            *(f32_text(abs(st[f"train_err_{c}"])) for c in "rcs"))
        if tol is not None:
            s += f" (stops at <= {f32_text(tol)} for {_count(hold)} samples)" if hold else \
                f" (tolerance {f32_text(tol)})"
        if int(st.get("train_no_teacher", 0)):
            s += f"; {int(st['train_no_teacher'])} samples waited for the ekf teacher"
    return s


def _calibration(a, node: Node, proto: Protocol, verb: str, rest: list[str]) -> int:
    sub = rest[0]
    if verb == "train" and sub in ("start", "stop", "abort", "save"):
        op = {"start": "TRAIN_START", "stop": "TRAIN_STOP", "abort": "TRAIN_ABORT",
              "save": "SAVE_WEIGHTS"}[sub]
        teacher = rest[1] if len(rest) > 1 else "ekf"
        value = float(TRAIN_TEACHER[teacher]) if sub == "start" else 0.0
        res, got = node.command(node.op(op, f"train {sub}"), 0, value)
        desc = f"train {sub}" + (f" (teacher {teacher})" if sub == "start" else "")
        if sub == "save" and res == 0:
            desc += f": version {_count(got)}"
    elif verb == "weights" and sub == "load":
        res, got = node.command(node.op("LOAD_WEIGHTS", "weights load"))
        desc = "weights load" + (f": version {_count(got)}" if res == 0 else "")
    elif verb == "weights":  # info, from the node
        _need_signals(proto, "weights info", WEIGHTS_SIGNALS)
        st = node.status(_status_seconds(proto), need=WEIGHTS_SIGNALS)
        if not all(k in st for k in WEIGHTS_SIGNALS):
            raise ToolError(f"node {a.node} sent no weights STATUS pages within "
                            f"{_status_seconds(proto):.1f} s", EXIT_SILENT)
        name = proto.choices("STATUS", "weights_state").get(int(st["weights_state"]),
                                                             f"state {int(st['weights_state'])}")
        words = WEIGHTS_WORDS.get(name, name)
        version, crc = int(st["weights_version"]), int(st["weights_crc"])
        if name == "none":
            print(f"node {a.node}: weights: none (the least-squares design)")
        elif name == "corrupt":
            print(f"node {a.node}: weights: none (the least-squares design); {words}")
        elif name == "mismatch":
            print(f"node {a.node}: weights: none (the least-squares design); {words} "
                  f"(version {version}, crc 0x{crc:08X})")
        elif name == "trained":
            start = (f"version {version} (crc 0x{crc:08X})" if version
                     else "the least-squares design")
            print(f"node {a.node}: weights: trained from {start}, not saved")
        else:
            print(f"node {a.node}: weights: version {version}, crc 0x{crc:08X} ({words})")
        return 0
    else:  # train status
        _need_signals(proto, "train status", TRAIN_SIGNALS)
        tol = hold = None
        for name in ("train_tol", "train_hold"):
            if name in node.params:
                r, v = node.command("GET_PARAM", node.params[name])
                if r == 0:
                    tol, hold = (v, hold) if name == "train_tol" else (tol, v)
        wait = float(rest[2]) if len(rest) == 3 else None
        end = time.monotonic() + (wait or 0.0)
        seen_training = False
        while True:
            st = node.status(_status_seconds(proto))
            if "mode" not in st and "train_updates" not in st:
                raise ToolError(f"node {a.node} sent no STATUS within "
                                f"{_status_seconds(proto):.1f} s", EXIT_SILENT)
            training = int(st.get("mode", -1)) == MODE_TRAINING
            seen_training |= training
            if wait is None:
                print(f"node {a.node}: {_train_words(node, st, tol, hold)}")
                return 0
            if not training:
                state = node.p.choices("STATUS", "train_state").get(
                    int(st.get("train_state", -1)), "") if "train_state" in st else ""
                trained = bool((st.get("info") or {}).get("trained")) or state == "rule"
                print(f"node {a.node}: training ended: {_train_words(node, st, tol, hold)}")
                if trained:
                    return 0
                print(f"node {a.node}: stopped before the stopping rule was met"
                      + ("" if seen_training else " (it was not training)"), file=sys.stderr)
                return EXIT_NOT_TRAINED
            if time.monotonic() >= end:
                print(f"node {a.node}: still training after {wait:g} s: "
                      f"{_train_words(node, st, tol, hold)}", file=sys.stderr)
                return EXIT_STILL_TRAINING
            print(f"node {a.node}: {_train_words(node, st, tol, hold)}", flush=True)
    if res == 0:
        print(f"node {a.node}: ok: {desc}")
        return 0
    why = node.why(res)
    print(f"node {a.node}: refused: {desc}: {why}{locked_hint(node.results, res)}",
          file=sys.stderr)
    return refusal_exit(node.results, res)


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _show(proto: Protocol, name: str, v: float) -> str:
    """A parameter's value in words: its enum name, or the number and its
    unit (the DBC's)."""
    spec = param_specs(proto).get(name)
    if spec is None:  # a DBC without the parameters described (before 1.5)
        if name == "estimator" and math.isfinite(v) and v == int(v):
            return proto.choices("ESTIMATE_INFO", "estimator").get(int(v), _fmt(v))
        return _fmt(v)
    if spec.enum and math.isfinite(v) and v == int(v) and int(v) in spec.enum:
        return spec.enum[int(v)]
    return spec.with_unit(_fmt(v))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-cmd", description=__doc__.split("\n\n")[0],
                                 epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(ap, log=False, required=False)  # `key` and `weights info FILE` need no bus
    ap.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for a RESPONSE")
    kg = ap.add_mutually_exclusive_group()
    kg.add_argument("--key", metavar="KEY", default=None,
                    help="the node's unlock key (10 hex digits): a verb that changes the node "
                         "is sent between UNLOCK and LOCK (docs/security.md)")
    kg.add_argument("--key-file", metavar="FILE", default=None,
                    help="as --key, the key from the first line of FILE ($PLUMB_KEY too)")
    ap.add_argument("--status-time", type=float, default=None, metavar="S",
                    help="train status, weights info: seconds to listen to STATUS (default: "
                         "one and a half cycles of its pages)")
    ap.add_argument("verb", help="see below")
    ap.add_argument("args", nargs=argparse.REMAINDER)
    a = ap.parse_args(argv)
    global _STATUS_TIME
    _STATUS_TIME = a.status_time
    try:
        return run(a)
    except ToolError as e:
        print(f"plumb-cmd: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
