#!/usr/bin/python3
"""Brace every if/else/for/while/do body of one file (MISRA C:2012 rule 15.6).

    tests/static/braces.py BUILD FILE [TARGET]

BUILD is a build directory with a compile_commands.json (build/static/board
or build/static/host, as scripts/static.sh configures them), FILE a source
it compiles, TARGET the file to edit (default FILE; a header that FILE
includes). The statements are the ones clang-tidy-14's
readability-braces-around-statements finds; its own --fix puts each `}` on
a line of its own at column 0, so this applies the same insertions with the
code's layout instead:

    if (c) return x;          ->  if (c) { return x; }
    if (c)                    ->  if (c) {
        x = 1;                        x = 1;
    else                          } else {
        x = 2;                        x = 2;
                                  }

A trailing comment of a one-line statement stays after the `}`. Only
braces are inserted, so the object code is unchanged (compare the objects
before and after). Run it once per configuration whose #if branches differ
(board, board-qemu, host). Needs clang-tidy-14 and python3-yaml (a
dependency of Debian's clang-tidy-14).
"""
import os
import re
import subprocess
import sys
import tempfile

import yaml


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__.split("\n\n")[1])
    build, tu = sys.argv[1], os.path.abspath(sys.argv[2])
    target = os.path.abspath(sys.argv[3] if len(sys.argv) > 3 else sys.argv[2])
    with open(os.path.join(build, "compile_commands.json")) as f:
        cross = "arm-none-eabi" in f.read()
    # clang does not know the cross compiler's newlib headers by itself
    extra = ["--extra-arg=-isystem/usr/lib/arm-none-eabi/include"] if cross else []
    with tempfile.TemporaryDirectory() as td:
        fx = os.path.join(td, "fixes.yaml")
        subprocess.run(["clang-tidy-14", "-p", build,
                        "--checks=-*,readability-braces-around-statements",
                        "--header-filter=" + re.escape(target) + "$", "--export-fixes=" + fx,
                        "--extra-arg=-Wno-error", *extra, tu],
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
        if not os.path.exists(fx):
            print("%s: nothing to brace" % os.path.relpath(target))
            return
        with open(fx) as f:
            doc = yaml.safe_load(f)
    with open(target, "rb") as f:
        src = f.read().decode()
    if len(src.encode()) != len(src):
        sys.exit("%s: not ASCII (clang-tidy's offsets are bytes)" % target)

    def indent_at(pos):
        start = src.rfind("\n", 0, pos) + 1
        return re.match(r"[ \t]*", src[start:]).group(0)

    edits = []
    for d in doc.get("Diagnostics") or []:
        reps = [r for r in d["DiagnosticMessage"]["Replacements"]
                if os.path.abspath(r["FilePath"]) == target]
        if len(reps) != 2:
            continue
        o, c = sorted(reps, key=lambda r: r["Offset"])
        if o["ReplacementText"].strip() != "{" or c["ReplacementText"].strip() != "}":
            sys.exit("%s: unexpected fix %r %r" % (target, o, c))
        op, cl = o["Offset"], c["Offset"]
        body = src[op:cl]
        first = op + len(body) - len(body.lstrip())  # the body's first character
        # the header's indentation: the body's less one level when the body
        # starts a line (the header may span lines), else the header line's
        if "\n" in src[op:first] and indent_at(first).endswith("    "):
            ind = indent_at(first)[:-4]
        else:
            ind = indent_at(op)
        end = op + len(body.rstrip())
        els = c["ReplacementText"].startswith("}")  # an else follows
        # a trailing /* comment */ on the statement's line stays outside
        # (before an else it stays inside: the text up to the else is replaced)
        if not els and src[op:end].endswith("*/"):
            cs = src.rfind("/*", op, end)
            if cs > 0 and "\n" not in src[cs:end] and src[op:cs].rstrip().endswith((";", "}")):
                end = op + len(src[op:cs].rstrip())
        multi = "\n" in src[op:end]
        edits.append((op, 0, " {"))
        if els:
            edits.append((end, cl - end, "\n" + ind + "} ") if multi else (end, 0, " }"))
        else:
            edits.append((end, 0, "\n" + ind + "}") if multi else (end, 0, " }"))
    out = src
    for pos, length, text in sorted(edits, key=lambda e: e[0], reverse=True):
        out = out[:pos] + text + out[pos + length:]
    with open(target, "w") as f:
        f.write(out)
    print("%s: %d statements braced" % (os.path.relpath(target), len(edits) // 2))


if __name__ == "__main__":
    main()
