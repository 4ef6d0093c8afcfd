"""The shared LSQ vectors (also read by tests/unit/test_lsq.c)."""
import os

import numpy as np

from plumb_tools.model import crb_alpha_r, lsq_coefficients
from plumb_tools.vectors import CASES, read_cases

VEC = os.path.join(os.path.dirname(__file__), "..", "..", "tests", "vectors", "lsq_cases.txt")


def test_vectors_file_matches_numpy():
    cases = read_cases(VEC)
    assert len(cases) == len(CASES)
    for c, (k, dt, w, xi, eq) in zip(cases, CASES):
        assert (c["k"], c["dt"], c["w"], c["xi"], c["eq"]) == (k, dt, w, xi, eq)
        np.testing.assert_allclose(c["coef"], lsq_coefficients(k, dt, w, xi, eq), rtol=0, atol=1e-12)
        assert np.sqrt(c["crb"]) * 2.0 == np.float64(crb_alpha_r(2.0, k, dt, w, xi, eq)) or \
            abs(np.sqrt(c["crb"]) * 2.0 - crb_alpha_r(2.0, k, dt, w, xi, eq)) < 1e-12


def test_coefficients_reproduce_the_basis():
    """L H = I: each row extracts its own parameter exactly."""
    for c in read_cases(VEC):
        from plumb_tools.model import design_matrix
        h = design_matrix(c["k"], c["dt"], c["w"], c["xi"], c["eq"])
        np.testing.assert_allclose(c["coef"] @ h, np.eye(3), atol=1e-9)


def test_q31_vectors_file_is_up_to_date(tmp_path):
    """tests/vectors/q31_cases.txt is what numpy gives now."""
    from plumb_tools import q31_vectors
    fresh = tmp_path / "q31.txt"
    assert q31_vectors.main([str(fresh)]) == 0
    have = open(os.path.join(os.path.dirname(VEC), "q31_cases.txt")).read()
    a, b = have.splitlines(), fresh.read_text().splitlines()
    assert len(a) == len(b)
    for x, y in zip(a, b):  # numbers to 1e-5 LSB (BLAS rounding may differ by machine)
        if x != y:
            fx, fy = x.split(), y.split()
            assert fx[:2] == fy[:2] and fx[-1] == fy[-1], (x, y)
            assert all(abs(float(p) - float(q)) < 1e-5 for p, q in zip(fx[2:5], fy[2:5])), (x, y)
