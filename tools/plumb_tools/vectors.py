"""Shared test vectors: least-squares coefficients, checked by C and Python.

`python -m plumb_tools.vectors tests/vectors/lsq_cases.txt` rewrites the
file from numpy's pseudo-inverse (SVD). tests/unit/test_lsq.c checks the
firmware's design (Cholesky of the centred Gram matrix, double) against it,
and tools/tests/test_vectors.py checks that numpy still gives the same.

Format: '#' comment lines; per case a line
    case K DT_S OMEGA_RAD_S XI EQUILIBRIUM(0 stable, 1 unstable) CRB_FACTOR
then K lines 'J L_R L_U L_V' (j = 0 oldest sample; u, v as in osc.h).
"""
from __future__ import annotations

import sys

import numpy as np

from .model import design_matrix

CASES = [
    (16, 1e-3, 2 * np.pi * 20.0, 0.0, "stable"),
    (50, 1e-3, 2 * np.pi * 20.0, 0.0, "stable"),      # one whole period
    (37, 1e-3, 2 * np.pi * 13.0, 0.0, "stable"),      # a fraction of periods
    (64, 2e-3, 2 * np.pi * 5.0, 1.5, "stable"),       # damped
    (40, 1e-3, 2 * np.pi * 4.0, 0.0, "unstable"),
    (40, 1e-3, 2 * np.pi * 4.0, 2.0, "unstable"),     # damped, unstable
]


def case_lines(k, dt, w, xi, eq):
    h = design_matrix(k, dt, w, xi, eq)
    pinv = np.linalg.pinv(h)
    crb = np.linalg.inv(h.T @ h)[0, 0]
    out = [f"case {k} {dt!r} {w!r} {xi!r} {0 if eq == 'stable' else 1} {float(crb)!r}"]
    out += [f"{j} {float(pinv[0, j])!r} {float(pinv[1, j])!r} {float(pinv[2, j])!r}" for j in range(k)]
    return out


def read_cases(path):
    cases = []
    with open(path) as f:
        lines = [ln.split() for ln in f if ln.strip() and not ln.startswith("#")]
    i = 0
    while i < len(lines):
        head = lines[i]
        assert head[0] == "case"
        k = int(head[1])
        coef = np.array([[float(x) for x in ln[1:]] for ln in lines[i + 1:i + 1 + k]]).T
        cases.append({"k": k, "dt": float(head[2]), "w": float(head[3]), "xi": float(head[4]),
                      "eq": "stable" if head[5] == "0" else "unstable",
                      "crb": float(head[6]), "coef": coef})
        i += 1 + k
    return cases


def write_vector_file(argv, doc: str, lines_of) -> int:
    """CLI of the vector writers: one argument, the file; --help prints doc."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or argv[0] in ("-h", "--help"):
        print(doc)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    with open(argv[0], "w") as f:
        f.write("\n".join(lines_of()) + "\n")
    return 0


def _lsq_lines():
    lines = ["# Least-squares coefficient vectors (numpy pinv). Regenerate with:",
             "#   python -m plumb_tools.vectors tests/vectors/lsq_cases.txt"]
    for c in CASES:
        lines += case_lines(*c)
    return lines


def main(argv=None):
    return write_vector_file(argv, __doc__, _lsq_lines)


if __name__ == "__main__":
    sys.exit(main())
