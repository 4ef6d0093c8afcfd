"""The DBC additions the calibration workflow asks for (docs/calibration.md,
"Hooks"), applied to a copy of tools/plumb.dbc: the tests of the calibration
verbs run against it until the lead puts them into the DBC itself. Numbers
follow whatever the DBC has (the next free opcode, parameter index, STATUS
page), so it stays valid while the protocol grows; the tools go by name."""
from __future__ import annotations

import re

from plumb_tools.busio import DBC_PATH

OPCODES = ["TRAIN_ABORT", "SAVE_WEIGHTS", "LOAD_WEIGHTS"]
PARAMS = ["train_tol", "train_hold"]
# page name -> [(signal, start, length, signed/float, unit)]
PAGES = [
    ("train_steps", [("train_updates", 8, 32, "u", ""), ("train_within", 40, 24, "u", "")]),
    ("train_err_r", [("train_err_r", 8, 32, "f", "rad")]),
    ("train_err_c", [("train_err_c", 8, 32, "f", "rad")]),
    ("train_err_s", [("train_err_s", 8, 32, "f", "rad")]),
    ("weights_version", [("weights_version", 8, 32, "u", ""), ("weights_state", 40, 8, "u", "")]),
    ("weights_crc", [("weights_crc", 8, 32, "u", "")]),
]


def _extend_val(text: str, head: str, names: list[str]) -> tuple[str, int]:
    m = re.search(rf"^{re.escape(head)}((?: \d+ \"[^\"]*\")+) ;$", text, re.M)
    assert m, head
    first = max(int(n) for n in re.findall(r" (\d+) \"", m.group(1))) + 1
    add = "".join(f' {first + i} "{n}"' for i, n in enumerate(names))
    return text[:m.end(1)] + add + text[m.end(1):], first


def draft(src: str = DBC_PATH) -> tuple[str, dict]:
    """(DBC text with the additions, {name: number assigned})."""
    with open(src) as f:
        t = f.read()
    nums = {}
    for head in ("VAL_ 128 opcode", "VAL_ 144 opcode"):
        t, first = _extend_val(t, head, OPCODES)
    nums.update({n: first + i for i, n in enumerate(OPCODES)})
    for head in ("VAL_ 128 index", "VAL_ 144 index"):
        t, first = _extend_val(t, head, PARAMS)
    nums.update({n: first + i for i, n in enumerate(PARAMS)})
    t, p0 = _extend_val(t, "VAL_ 768 page", [p for p, _ in PAGES])
    nums.update({p: p0 + i for i, (p, _) in enumerate(PAGES)})
    last = p0 + len(PAGES) - 1
    t = re.sub(r"(BO_ 768 STATUS: 8 PLUMB\n SG_ page M : 0\|8@1\+ \(1,0\) \[0\|)\d+\]",
               rf"\g<1>{last}]", t)
    sg, vt = [], []
    for i, (_, sigs) in enumerate(PAGES):
        for name, start, length, kind, unit in sigs:
            if kind == "f":
                sg.append(f' SG_ {name} m{p0 + i} : {start}|{length}@1- (1,0) '
                          f'[-3.4e+38|3.4e+38] "{unit}" HOST')
                vt.append(f"SIG_VALTYPE_ 768 {name} : 1;")
            else:
                sg.append(f' SG_ {name} m{p0 + i} : {start}|{length}@1+ (1,0) '
                          f'[0|{(1 << length) - 1}] "{unit}" HOST')
    m = re.search(r"BO_ 768 STATUS: 8 PLUMB\n(?: SG_ .*\n)+", t)
    t = t[:m.end()] + "\n".join(sg) + "\n" + t[m.end():]
    m = list(re.finditer(r"^SIG_VALTYPE_ .*$", t, re.M))[-1]
    t = t[:m.end()] + "\n" + "\n".join(vt) + t[m.end():]
    return t, nums
