"""plumb-cmd: one command to a plumb node, its answer in words.

Every verb first asks the node its protocol version (GET_VERSION), so a
silent node or a DBC that does not match the firmware is reported before
anything changes.
"""
from __future__ import annotations

import argparse
import random
import struct
import sys
import time

from .busio import (EXIT_SILENT, EXIT_USAGE, Protocol, ToolError, add_bus_args, check_protocol,
                    dbc_protocol, fmt32, load_dbc, open_bus)

RESULT_EXIT_BASE = 10  # exit code of a refusal = 10 + the RESPONSE result code

EPILOG = """verbs:
  ping [VALUE]             the node echoes VALUE
  version                  firmware and protocol version (checked against the DBC)
  select ESTIMATOR         kf, lsq, adaline, kf-q31, lsq-q31, adaline-q31
  get NAME | get --all     a parameter (names as in the DBC: omega_hz, sigma, window, ...)
  set NAME VALUE           set a parameter (estimator takes a name too)
  reset                    restart the selected estimator
  train-start, train-stop  ADALINE training on / off; the targets come as
                           TRAINING_TARGET frames (plumb-replay --targets)
  save, load               store / recall the configuration

exit status: 0 done; 1 bus error (interface missing or down, port absent);
2 usage; 3 node silent (no RESPONSE within --timeout); 4 protocol mismatch
(the firmware's protocol major version differs from the DBC's); 10 + the
RESPONSE result on a refusal: 11 UNKNOWN_OPCODE, 12 BAD_INDEX,
13 OUT_OF_RANGE, 14 BAD_DLC, 15 REJECTED, 16 STORAGE_ERROR.

examples:
  plumb-cmd --can vcan0 version
  plumb-cmd --can vcan0 --node 2 set window 500
  plumb-cmd --can vcan0 select kf-q31
  plumb-cmd --slcan socket://127.0.0.1:5555 get --all
"""


class Node:
    def __init__(self, bus, proto: Protocol, timeout: float):
        self.bus, self.p, self.timeout = bus, proto, timeout
        self.seq = random.randrange(256)
        self.ops = {v: k for k, v in proto.choices("COMMAND", "opcode").items()}
        self.results = proto.choices("RESPONSE", "result")
        self.params = {v: k for k, v in proto.choices("COMMAND", "index").items()}
        self.fw = None  # the last FW_VERSION seen (the node sends it just before its RESPONSE)

    def command(self, op: str, index: int = 0, value: float = 0.0) -> tuple[int, float]:
        self.seq = (self.seq + 1) & 0xFF
        data = bytes([self.seq, self.ops[op], index, 0]) + struct.pack("<f", value)
        import can
        self.bus.send(can.Message(arbitration_id=self.p.id("COMMAND"), data=data,
                                  is_extended_id=False))
        deadline = time.monotonic() + self.timeout
        rid, vid = self.p.id("RESPONSE"), self.p.id("FW_VERSION")
        while (left := deadline - time.monotonic()) > 0:
            m = self.bus.recv(min(left, 0.1))
            if m is None:
                continue
            if m.arbitration_id == vid:
                d = self.p.decode(m)
                self.fw = d.signals if d else self.fw
            elif m.arbitration_id == rid and len(m.data) == 8 and m.data[0] == self.seq:
                return m.data[2], struct.unpack("<f", bytes(m.data[4:8]))[0]
        raise ToolError(f"node {self.p.node} silent: no RESPONSE to {op} within "
                        f"{self.timeout:g} s", EXIT_SILENT)

    def version(self) -> dict:
        self.fw = None
        res, value = self.command("GET_VERSION")
        major, minor = int(value) // 256, int(value) % 256
        return {"result": res, "proto": (major, minor), "fw": self.fw}

    def param_index(self, name: str) -> int:
        if name not in self.params:
            raise ToolError(f"unknown parameter {name!r}; parameters: {', '.join(self.params)}",
                            EXIT_USAGE)
        return self.params[name]


def _estimator_id(proto: Protocol, name: str) -> int:
    est = {v: k for k, v in proto.choices("ESTIMATE_INFO", "estimator").items()}
    if name not in est:
        raise ToolError(f"unknown estimator {name!r}; estimators: {', '.join(est)}", EXIT_USAGE)
    return est[name]


def _fmt(v: float) -> str:
    return fmt32(v)


def run(a) -> int:
    db = load_dbc(a.dbc)
    proto = Protocol(db, a.node)
    verb, rest = a.verb, a.args
    nargs = {"ping": (0, 1), "version": (0, 0), "select": (1, 1), "get": (1, 1), "set": (2, 2),
             "reset": (0, 0), "train-start": (0, 0), "train-stop": (0, 0), "save": (0, 0),
             "load": (0, 0)}
    if verb not in nargs:
        raise ToolError(f"unknown verb {verb!r} (plumb-cmd --help lists them)", EXIT_USAGE)
    lo, hi = nargs[verb]
    if not lo <= len(rest) <= hi:
        raise ToolError(f"{verb}: wrong number of arguments (plumb-cmd --help)", EXIT_USAGE)
    bus = open_bus(a)
    try:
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
        if verb == "ping":
            value = float(rest[0]) if rest else 1.0
            res, got = node.command("PING", 0, value)
            op_desc = f"ping {_fmt(value)} -> {_fmt(got)}"
        elif verb == "select":
            res, got = node.command("SELECT_ESTIMATOR", 0, _estimator_id(proto, rest[0]))
            op_desc = f"estimator {rest[0]}"
        elif verb == "get":
            if rest[0] == "--all":
                worst = 0
                for name, idx in node.params.items():
                    res, got = node.command("GET_PARAM", idx)
                    print(f"{name} = {_show(proto, name, got)}" if res == 0
                          else f"{name}: {node.results.get(res, res)}")
                    worst = worst or res
                return RESULT_EXIT_BASE + worst if worst else 0
            res, got = node.command("GET_PARAM", node.param_index(rest[0]))
            op_desc = f"{rest[0]} = {_show(proto, rest[0], got)}"
        elif verb == "set":
            name = rest[0]
            idx = node.param_index(name)
            if name == "estimator" and not _is_number(rest[1]):
                value = float(_estimator_id(proto, rest[1]))
            else:
                try:
                    value = float(rest[1])
                except ValueError:
                    raise ToolError(f"set {name}: {rest[1]!r} is not a number", EXIT_USAGE)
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
        why = node.results.get(res, f"result {res}")
        extra = f" (the value now in force: {_show(proto, rest[0], got)})" if verb == "set" else ""
        print(f"node {a.node}: refused: {verb} {' '.join(rest)}: {why}{extra}", file=sys.stderr)
        return RESULT_EXIT_BASE + res
    finally:
        bus.shutdown()


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _show(proto: Protocol, name: str, v: float) -> str:
    if name == "estimator":
        return proto.choices("ESTIMATE_INFO", "estimator").get(int(v), _fmt(v))
    return _fmt(v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-cmd", description=__doc__.split("\n\n")[0],
                                 epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(ap, log=False)
    ap.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for a RESPONSE")
    ap.add_argument("verb", help="see below")
    ap.add_argument("args", nargs=argparse.REMAINDER)
    a = ap.parse_args(argv)
    try:
        return run(a)
    except ToolError as e:
        print(f"plumb-cmd: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
