"""Which plumb nodes are on a bus: `plumb-cmd scan`.

GET_VERSION to every node number (0..15) at once, then listening: a node is
present when it answers (RESPONSE with the protocol version; FW_VERSION
with the firmware's) or only sends HEARTBEATs (e.g. a node whose command
path is busy). Everything is looked up in the DBC.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from .busio import NODE_MAX, Protocol, ToolError

SCAN_SEQ = 0xA5  # cmd_seq of the scan's GET_VERSION (any value: each node answers its own)


@dataclass
class Node:
    node: int
    proto: tuple[int, int] | None = None   # from the RESPONSE to GET_VERSION
    firmware: str | None = None            # from FW_VERSION: "major.minor.patch (build N)"
    heartbeat: dict | None = None          # the last HEARTBEAT's signals
    heartbeats: int = 0

    def words(self, state_names: dict[int, str]) -> str:
        parts = []
        if self.firmware:
            parts.append(f"firmware {self.firmware}")
        if self.proto:
            parts.append(f"protocol {self.proto[0]}.{self.proto[1]}")
        else:
            parts.append("no answer to GET_VERSION")
        if self.heartbeat is not None:
            st = int(self.heartbeat.get("state", -1))
            up = float(self.heartbeat.get("uptime_ms", 0)) / 1000.0
            parts.append(f"{state_names.get(st, f'state {st}')}, up {up:.1f} s")
        else:
            parts.append("no heartbeat seen")
        return f"node {self.node}: " + ", ".join(parts)


def scan(bus, db, seconds: float = 1.2) -> list[Node]:
    """The nodes present on `bus` (a python-can Bus), by node number."""
    import can
    cmd = db.get_message_by_name("COMMAND")
    ops = {str(v): int(k) for k, v in cmd.get_signal_by_name("opcode").choices.items()}
    base = {m.name: m.frame_id for m in db.messages}
    found: dict[int, Node] = {}
    data = cmd.encode({"cmd_seq": SCAN_SEQ, "opcode": ops["GET_VERSION"], "index": 0, "value": 0.0})
    for n in range(NODE_MAX + 1):
        msg = can.Message(arbitration_id=cmd.frame_id + n, data=data, is_extended_id=False)
        for attempt in range(100):  # 16 frames at once can fill a transmit queue (ENOBUFS)
            try:
                bus.send(msg, timeout=0.2)
                break
            except can.CanOperationError as e:
                if attempt == 99:
                    raise ToolError(f"scan: cannot send GET_VERSION to node {n}: {e} (no other "
                                    f"node acknowledging on the bus?)") from e
                time.sleep(0.01)
    watch = {base[name] + n: (name, n) for name in ("RESPONSE", "FW_VERSION", "HEARTBEAT")
             for n in range(NODE_MAX + 1)}
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        m = bus.recv(min(left, 0.1))
        if m is None or m.is_extended_id or m.is_error_frame or m.arbitration_id not in watch:
            continue
        name, n = watch[m.arbitration_id]
        try:
            sig = db.get_message_by_name(name).decode(bytes(m.data), decode_choices=False)
        except Exception:  # not a frame of the DBC's layout: not a plumb node
            continue
        node = found.setdefault(n, Node(n))
        if name == "RESPONSE":
            if int(sig["cmd_seq"]) == SCAN_SEQ and int(sig["opcode"]) == ops["GET_VERSION"]:
                v = float(sig["value"])
                if v == v and 0 <= v <= 0xFFFF and v == int(v):
                    node.proto = (int(v) // 256, int(v) % 256)
        elif name == "FW_VERSION":
            node.firmware = (f"{int(sig['fw_major'])}.{int(sig['fw_minor'])}."
                             f"{int(sig['fw_patch'])} (build {int(sig['build'])})")
        else:
            node.heartbeat = sig
            node.heartbeats += 1
    return [found[k] for k in sorted(found)]


def state_names(db) -> dict[int, str]:
    return Protocol(db).choices("HEARTBEAT", "state")
