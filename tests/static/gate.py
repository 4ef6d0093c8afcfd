#!/usr/bin/env python3
"""The judge of the static analysis gates (scripts/static.sh, issue 11).

    gate.py --root DIR --deviations FILE --general F --misra F --tidy F [-v]

Reads the raw outputs of the three runs (cppcheck's general checks and its
MISRA C:2012 addon, both with the template
``{file}:{line}:{column}:{severity}:{id}:{message}``, and clang-tidy's
``file:line:col: warning: message [check]``), and the deviations
(tests/static/misra-deviations.md, its table: rule | category | where |
reason). Each finding is, in this order:

  generated     in a file a `generated` row names: excluded (every tool);
  out of scope  outside the tool's scope (MISRA: firmware/, hal/stm32f4/,
                hal/include/; cppcheck: firmware/, hal/; clang-tidy:
                firmware/, hal/, host_sim/): counted, not judged;
  deviated      covered by a deviation row (rule, and one of its places);
  a finding     anything else: the gate fails.

It prints one summary line per tool and exits 1 on any finding, on a
deviation that covers nothing (stale: remove it), on a malformed row, on a
deviated rule whose category is not the one given or is unknown here, and on
any deviation of a mandatory MISRA rule (never allowed). Standard library
only (Debian's python3).
"""
import argparse
import fnmatch
import os
import re
import sys
from collections import Counter, OrderedDict

# The categories of MISRA C:2012 (with Amendments 1 and 2, the rules
# cppcheck 2.10's addon knows) that a deviation may name. A rule that is
# not here cannot be deviated until its category is added (from the
# guidelines' Appendix A): the table is what the file's category column is
# checked against.
CATEGORY = {
    "1.4": "required", "2.7": "advisory", "7.3": "required",
    "8.9": "advisory", "9.2": "required", "9.3": "required",
    "10.1": "required", "10.3": "required", "10.4": "required",
    "10.5": "advisory", "10.6": "required", "10.7": "required",
    "10.8": "required", "11.1": "required", "11.4": "advisory",
    "11.5": "advisory", "11.8": "required", "12.1": "advisory",
    "12.2": "required", "12.3": "advisory", "12.4": "advisory",
    "13.1": "required", "13.3": "advisory", "13.4": "advisory",
    "14.4": "required", "15.1": "advisory", "15.4": "advisory",
    "15.5": "advisory", "15.6": "required", "15.7": "required",
    "16.4": "required", "17.1": "required", "17.7": "required",
    "17.8": "advisory", "18.4": "advisory", "19.2": "advisory",
    "20.1": "advisory", "20.5": "advisory", "20.7": "required",
    "20.10": "advisory", "21.6": "required", "21.15": "required",
    "21.16": "required",
}
# The mandatory rules: no deviation is permitted (MISRA Compliance:2020).
MANDATORY = {"9.1", "12.5", "13.6", "17.3", "17.4", "17.6", "19.1", "21.13",
             "21.17", "21.18", "21.19", "21.20", "22.2", "22.4", "22.5",
             "22.6"}

SCOPE = {
    "misra": ("firmware/", "hal/stm32f4/", "hal/include/"),
    "general": ("firmware/", "hal/"),
    "tidy": ("firmware/", "hal/", "host_sim/"),
}
TITLE = {
    "general": "cppcheck, general checks",
    "misra": "cppcheck, MISRA C:2012",
    "tidy": "clang-tidy",
}

CPPCHECK_LINE = re.compile(r"^(.*?):(\d+):(\d+):(\w+):([\w.\-]+):(.*)$")
TIDY_LINE = re.compile(r"^(.*?):(\d+):(\d+): (warning|error): (.*?)(?: \[([^\]]+)\])?$")
ANSI = re.compile(r"\x1b\[[0-9;]*m")
# what clang-tidy prints when it could not analyse a file
TIDY_CRASH = ("Error while processing", "Stack dump:", "PLEASE submit a bug report")


class Finding:
    def __init__(self, tool, path, line, col, rule, message):
        self.tool, self.path, self.line, self.col = tool, path, line, col
        self.rule, self.message = rule, message

    def key(self):
        return (self.path, self.line, self.col, self.rule)

    def __str__(self):
        return "%s:%d:%d: %s: %s" % (self.path, self.line, self.col, self.rule, self.message)


class Deviation:
    def __init__(self, lineno, rule, category, where, reason):
        self.lineno, self.rule, self.category = lineno, rule, category
        self.where, self.reason = where, reason
        self.places = []  # (glob, first line, last line) or (glob, None, None)
        self.count = 0

    def label(self):
        return "%s (%s, %s)" % (self.rule, self.category, ", ".join(self.where))

    def covers(self, f):
        if self.category == "generated":
            return self._at(f)
        if self.rule.startswith("cppcheck:"):
            return f.tool == "general" and f.rule == self.rule[len("cppcheck:"):] and self._at(f)
        return f.tool == "misra" and f.rule == "misra-c2012-" + self.rule and self._at(f)

    def _at(self, f):
        for glob, first, last in self.places:
            if fnmatch.fnmatchcase(f.path, glob) and (first is None or first <= f.line <= last):
                return True
        return False


def rel(root, path):
    path = os.path.normpath(path if os.path.isabs(path) else os.path.join(root, path))
    r = os.path.relpath(path, root)
    return r if not r.startswith("..") else path


def read_cppcheck(tool, root, fname, errors):
    out = OrderedDict()
    with open(fname, encoding="utf-8", errors="replace") as fh:
        for raw in fh:
            raw = raw.rstrip("\n")
            if not raw.strip():
                continue
            m = CPPCHECK_LINE.match(raw)
            if not m:
                # cppcheck's own chatter (e.g. a crashed addon): never ignored
                errors.append("%s: unexpected cppcheck output: %s" % (fname, raw))
                continue
            path, line, col, _sev, rid, msg = m.groups()
            if tool == "misra" and not rid.startswith("misra"):
                continue  # the general run reports cppcheck's own checks
            f = Finding(tool, rel(root, path), int(line), int(col), rid, msg.strip())
            out.setdefault(f.key(), f)
    return list(out.values())


def read_tidy(root, fname, errors):
    out = OrderedDict()
    with open(fname, encoding="utf-8", errors="replace") as fh:
        for raw in fh:
            text = ANSI.sub("", raw.rstrip("\n"))
            m = TIDY_LINE.match(text)
            if not m:
                if any(s in text for s in TIDY_CRASH):
                    errors.append("%s: clang-tidy failed: %s" % (fname, text))
                continue
            path, line, col, _kind, msg, check = m.groups()
            f = Finding("tidy", rel(root, path), int(line), int(col), check or "clang-tidy-error",
                        msg)
            out.setdefault(f.key(), f)
    return list(out.values())


def cells(line):
    """The cells of a markdown table row (`\\|` is a | inside a cell), or None."""
    s = line.strip()
    if not (s.startswith("|") and s.endswith("|")):
        return None
    return [c.strip().replace("\\|", "|").replace("`", "")
            for c in re.split(r"(?<!\\)\|", s[1:-1])]


def read_deviations(fname, errors):
    devs = []
    place = re.compile(r"^([^:\s]+)(?::(\d+)(?:-(\d+))?)?$")
    with open(fname, encoding="utf-8") as fh:
        for n, line in enumerate(fh, 1):
            c = cells(line)
            if c is None or c[0].lower() == "rule" or set("".join(c)) <= set("-: "):
                continue
            if len(c) != 4:
                errors.append("%s:%d: a table row of %d cells, not 4 (rule | category | "
                              "where | reason; a | in a cell is \\|)" % (fname, n, len(c)))
                continue
            rule, cat, where, reason = c[0], c[1].lower(), c[2], c[3]
            d = Deviation(n, rule, cat, [w.strip() for w in where.split(",") if w.strip()],
                          reason)
            bad = None
            if len(reason) < 20:
                bad = "no reason (or too short to be one)"
            elif cat == "generated":
                if rule != "*":
                    bad = "a generated row has rule *"
            elif rule.startswith("cppcheck:"):
                if cat != "-":
                    bad = "a cppcheck row has category -"
            elif not re.match(r"^\d+\.\d+$", rule):
                bad = "rule %r: a MISRA rule number (15.5), cppcheck:<id> or * (generated)" % rule
            elif rule in MANDATORY or cat == "mandatory":
                bad = "rule %s is mandatory: it cannot be deviated" % rule
            elif rule not in CATEGORY:
                bad = "rule %s: its category is not in gate.py's table (add it)" % rule
            elif CATEGORY[rule] != cat:
                bad = "rule %s is %s, not %s" % (rule, CATEGORY[rule], cat)
            for w in d.where:
                m = place.match(w)
                if not m:
                    bad = bad or "place %r: glob[:line[-line]]" % w
                    continue
                first = int(m.group(2)) if m.group(2) else None
                last = int(m.group(3)) if m.group(3) else first
                d.places.append((m.group(1), first, last))
            if not d.places:
                bad = bad or "no place"
            if bad:  # reported, and covers nothing
                errors.append("%s:%d: %s" % (fname, n, bad))
                continue
            devs.append(d)
    return devs


def judge(findings, tool, devs):
    res = {"generated": 0, "out": 0, "deviated": Counter(), "findings": []}
    for f in findings:
        gen = [d for d in devs if d.category == "generated" and d.covers(f)]
        if gen:
            gen[0].count += 1
            res["generated"] += 1
            continue
        if not f.path.startswith(SCOPE[tool]):
            res["out"] += 1
            continue
        dev = [d for d in devs if d.category != "generated" and d.covers(f)]
        if dev:
            dev[0].count += 1
            res["deviated"][dev[0].rule] += 1
            continue
        res["findings"].append(f)
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", required=True)
    ap.add_argument("--deviations", required=True)
    ap.add_argument("--general", required=True, help="cppcheck's general checks, raw")
    ap.add_argument("--misra", required=True, help="cppcheck's MISRA addon, raw")
    ap.add_argument("--tidy", required=True, help="clang-tidy, raw")
    ap.add_argument("--tidy-rc", type=int, default=0, help="run-clang-tidy's exit status")
    ap.add_argument("-v", "--verbose", action="store_true",
                    help="also list the deviated findings, per deviation")
    a = ap.parse_args()
    root = os.path.abspath(a.root)
    errors = []
    devs = read_deviations(a.deviations, errors)
    runs = OrderedDict([
        ("general", read_cppcheck("general", root, a.general, errors)),
        ("misra", read_cppcheck("misra", root, a.misra, errors)),
        ("tidy", read_tidy(root, a.tidy, errors)),
    ])
    failed = bool(errors)
    total = 0
    for tool, findings in runs.items():
        r = judge(findings, tool, devs)
        n = len(r["findings"])
        total += n
        dev_n = sum(r["deviated"].values())
        parts = ["%d finding%s" % (n, "" if n == 1 else "s")]
        if tool == "misra":
            parts.append("%d violations in all" % len(findings))
        if dev_n:
            parts.append("%d deviated (%s)" % (dev_n, ", ".join(
                "%s %d" % (k, v) for k, v in sorted(r["deviated"].items(),
                                                    key=lambda kv: (-kv[1], kv[0])))))
        parts.append("%d in generated code" % r["generated"])
        if r["out"]:
            parts.append("%d outside the scope (%s)" % (r["out"], " ".join(SCOPE[tool])))
        print("static: %s: %s" % (TITLE[tool], "; ".join(parts)))
        if n:
            by_rule = Counter(f.rule for f in r["findings"])
            print("static:   by rule: " + ", ".join(
                "%s %d" % (k, v) for k, v in sorted(by_rule.items(), key=lambda kv: (-kv[1], kv[0]))))
            for f in r["findings"]:
                print("  " + str(f))
            failed = True
    if a.tidy_rc not in (0, 1):
        errors.append("clang-tidy: exit status %d (crashed?)" % a.tidy_rc)
    for d in devs:
        if d.count == 0 and d.places:
            errors.append("%s:%d: deviation %s covers nothing: remove it" %
                          (a.deviations, d.lineno, d.label()))
    if a.verbose:
        for d in devs:
            print("static: deviation %s: %d" % (d.label(), d.count))
    for e in errors:
        print("static: error: " + e)
    failed = failed or bool(errors)
    print("static: %s" % ("FAILED (%d findings, %d errors)" % (total, len(errors))
                          if failed else "ok"))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
