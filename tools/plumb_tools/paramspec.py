"""The GET_PARAM / SET_PARAM parameters as tools/plumb.dbc describes them.

The DBC is the one place where a parameter's name, unit, valid values and
enum names are written down:

  - the names and indices: COMMAND (and RESPONSE) `index`'s value table;
  - per parameter, a string attribute of the database, `param_NAME`:

        BA_ "param_window" "unit=samples; range={0} | int [4, PLUMB_MAX_WINDOW];
                            redesigns=yes; applies=as above; valid=4 .. ...";

    keys, in this order, separated by "; ":
      unit       the unit ('' none);
      range      the values the node takes (OUT_OF_RANGE otherwise), a union
                 ('|') of pieces: `{v}` one value, `[lo, hi]` / `(lo, hi)`
                 an interval (closed / open ends, `inf`, or a C macro the
                 firmware defines, e.g. PLUMB_MAX_WINDOW), `int [...]` its
                 whole numbers; or
      enum       the name of a VAL_TABLE_ (or MESSAGE.signal with a value
                 table): the values are its numbers, the names its words;
      redesigns  yes: a change rebuilds the estimators (in the shadow slot);
      applies    when a change applies (docs/protocol.md);
      valid      the valid values in words (last: the rest of the string; by
                 default the range, rendered);
  - RESPONSE `reason`'s value table (names) and VAL_TABLE_ reason_text
    (words): why a command was refused.

codegen.py turns this into the firmware's tables (firmware/src/gen/
plumb_params_table.h: the range checks of plumb_param_check, the names,
plumb_param_redesigns) and the table in docs/protocol.md; plumb-cmd reads it
for units, enum names and ranges.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

KEYS = ("unit", "range", "enum", "redesigns", "applies", "valid")


class SpecError(ValueError):
    pass


@dataclass
class Piece:
    lo: float | str          # a number (math.inf allowed) or a C macro's name
    hi: float | str
    lo_open: bool = False
    hi_open: bool = False
    whole: bool = False      # whole numbers only

    def contains(self, v: float, macros: dict | None = None) -> bool | None:
        """v in the piece; None when a bound is a macro not in `macros`."""
        lo, hi = (_bound(b, macros) for b in (self.lo, self.hi))
        if lo is None or hi is None:
            return None
        if self.whole and v != math.floor(v):
            return False
        return (v > lo if self.lo_open else v >= lo) and (v < hi if self.hi_open else v <= hi)

    def words(self, name: str) -> str:
        w = "whole " if self.whole else ""
        lo, hi = self.lo, self.hi
        if lo == hi and not self.lo_open and not self.hi_open:
            return _num(lo)
        if lo == -math.inf and hi == math.inf:
            return "any finite number"
        if lo == -math.inf:
            return f"{w}{'<' if self.hi_open else '<='} {_num(hi)}".strip()
        if hi == math.inf:
            return f"{w}{'>' if self.lo_open else '>='} {_num(lo)}".strip()
        if not self.lo_open and not self.hi_open:
            return f"{w}{_num(lo)} .. {_num(hi)}"
        return (f"{w}{_num(lo)} {'<' if self.lo_open else '<='} {name} "
                f"{'<' if self.hi_open else '<='} {_num(hi)}")


def _bound(b, macros):
    if isinstance(b, str):
        return None if macros is None or b not in macros else float(macros[b])
    return b


def _num(v) -> str:
    if isinstance(v, str):
        return v
    if v == math.inf:
        return "inf"
    if v == -math.inf:
        return "-inf"
    return str(int(v)) if v == int(v) and abs(v) < 1e16 else f"{v:g}"


@dataclass
class Param:
    index: int
    name: str
    unit: str = ""
    pieces: list = field(default_factory=list)
    enum: dict = field(default_factory=dict)   # {value: name}
    enum_source: str = ""
    redesigns: bool = False
    applies: str = ""
    valid: str = ""

    def range_words(self) -> str:
        """The valid values, from the range (not the prose)."""
        if self.enum:
            return ", ".join(f"{k} {v}" for k, v in sorted(self.enum.items()))
        return ", or ".join(p.words(self.name) for p in self.pieces)

    def contains(self, v: float, macros: dict | None = None) -> bool | None:
        if not math.isfinite(v):
            return False
        got = [p.contains(v, macros) for p in self.pieces]
        if any(g is True for g in got):
            return True
        return None if any(g is None for g in got) else False

    def with_unit(self, text: str) -> str:
        return f"{text} {self.unit}" if self.unit else text


_NUM = r"[-+]?(?:inf|\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)|[A-Z_][A-Z0-9_]*"
_PIECE = re.compile(rf"^(int\s+)?([\[(])\s*({_NUM})\s*,\s*({_NUM})\s*([\])])$")
_ONE = re.compile(rf"^\{{\s*({_NUM})\s*\}}$")


def _val(t: str):
    t = t.strip()
    if re.fullmatch(r"[A-Z_][A-Z0-9_]*", t):
        return t
    return float(t)


def parse_range(text: str) -> list[Piece]:
    out = []
    for part in text.split("|"):
        part = part.strip()
        m = _ONE.match(part)
        if m:
            v = _val(m.group(1))
            out.append(Piece(v, v, whole=isinstance(v, float) and v == int(v)))
            continue
        m = _PIECE.match(part)
        if not m:
            raise SpecError(f"range piece {part!r}: not {{v}}, [lo, hi], (lo, hi) or int [...]")
        out.append(Piece(_val(m.group(3)), _val(m.group(4)), m.group(2) == "(",
                         m.group(5) == ")", bool(m.group(1))))
    return out


def parse_attribute(text: str) -> dict:
    """'unit=..; range=..; ...; valid=..' -> {key: text} (valid: the rest)."""
    out, rest = {}, text.strip()
    while rest:
        m = re.match(r"(\w+)=", rest)
        if not m or m.group(1) not in KEYS:
            raise SpecError(f"{rest[:30]!r}: expected one of {', '.join(k + '=' for k in KEYS)}")
        key, rest = m.group(1), rest[m.end():]
        if key == "valid":
            out[key], rest = rest.strip(), ""
        else:
            val, _, rest = rest.partition(";")
            out[key], rest = val.strip(), rest.strip()
    return out


def _choices(db, msg: str, sig: str) -> dict[int, str]:
    s = db.get_message_by_name(msg).get_signal_by_name(sig)
    return {int(k): str(v) for k, v in (s.choices or {}).items()}


def enum_table(db, source: str) -> dict[int, str]:
    if "." in source:
        msg, sig = source.split(".", 1)
        return _choices(db, msg, sig)
    tables = db.dbc.value_tables if db.dbc else {}
    if source not in tables:
        raise SpecError(f"enum={source}: no VAL_TABLE_ {source} in the DBC")
    return {int(k): str(v) for k, v in tables[source].items()}


def params(db) -> list[Param]:
    """Every parameter of the DBC, by index (a SpecError for one that is not described)."""
    names = _choices(db, "COMMAND", "index")
    attrs = db.dbc.attributes if db.dbc else {}
    out = []
    for idx, name in sorted(names.items()):
        a = attrs.get(f"param_{name}")
        if a is None:
            raise SpecError(f"parameter {idx} {name}: no attribute param_{name} in the DBC")
        kv = parse_attribute(str(a.value))
        p = Param(idx, name, unit=kv.get("unit", ""), redesigns=kv.get("redesigns") == "yes",
                  applies=kv.get("applies", ""))
        if ("range" in kv) == ("enum" in kv):
            raise SpecError(f"param_{name}: give range= or enum=, one of them")
        if "enum" in kv:
            p.enum_source = kv["enum"]
            p.enum = enum_table(db, kv["enum"])
            p.pieces = [Piece(float(k), float(k), whole=True) for k in sorted(p.enum)]
        else:
            p.pieces = parse_range(kv["range"])
        p.valid = kv.get("valid") or p.range_words()
        out.append(p)
    return out


def by_name(db) -> dict[str, Param]:
    return {p.name: p for p in params(db)}


def reasons(db) -> dict[int, tuple[str, str]]:
    """{reason: (NAME, words)} of RESPONSE `reason` ({} for a DBC before 1.5)."""
    msg = db.get_message_by_name("RESPONSE")
    if "reason" not in [s.name for s in msg.signals]:
        return {}
    names = _choices(db, "RESPONSE", "reason")
    words = {int(k): str(v) for k, v in (db.dbc.value_tables.get("reason_text") or {}).items()} \
        if db.dbc else {}
    return {k: (v, words.get(k, "")) for k, v in names.items()}
