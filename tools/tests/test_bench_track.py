"""The frequency-tracking part of plumb-bench: bounds, the float64 EKF twin,
and a smoke run of the tracking scenarios."""
import json
from dataclasses import replace

import numpy as np
import pytest

from plumb_tools import bench
from plumb_tools.hostsim import find_hostsim
from plumb_tools.model import crb_alpha_r, crb_alpha_r_4p, crb_alpha_r_4p_span, generate
from plumb_tools.refs import ekf64

W = 2 * np.pi * 2.0


def test_four_parameter_span_bound():
    tau = (np.arange(500) - 499) * 1e-3
    assert crb_alpha_r_4p_span(1e-5, tau, W, 5e-4, 8.66e-4) == pytest.approx(
        crb_alpha_r_4p(1e-5, 500, 1e-3, W, 5e-4, 8.66e-4), rel=1e-9)
    t = np.arange(4000) * 1e-3
    b = crb_alpha_r_4p_span(1e-5, t, W, 5e-4, 8.66e-4)
    # the amplitude's size does not matter, its phase little; w unknown costs little here
    assert crb_alpha_r_4p_span(1e-5, t, W, 5e-2, 8.66e-2) == pytest.approx(b, rel=1e-9)
    assert crb_alpha_r_4p_span(1e-5, t, W, 1e-3, 0.0) == pytest.approx(b, rel=1e-2)
    assert crb_alpha_r(1e-5, 4000, 1e-3, W) < b < 1.02 * crb_alpha_r(1e-5, 4000, 1e-3, W)
    # damping: the later samples carry less information on w, never less on alpha_r than none
    assert crb_alpha_r_4p_span(1e-5, t, W, 5e-4, 8.66e-4, xi=0.5) >= 0.99 * b


def test_ekf64_tracks_w_and_reaches_the_bound():
    p = replace(bench.BASE, duration_s=8.0, omega_offset_pct=3.0, seed=3)
    t, angle, truth = generate(p)
    r = ekf64(angle, 1e-3, W, 1e-5)
    assert r["steps"] == 0 and r["divergences"] == 0
    assert r["w"] / (W * 1.03) == pytest.approx(1.0, abs=1e-4)
    assert r["valid"][-1] and 200 < np.argmax(r["valid"]) < 3000
    b = crb_alpha_r_4p_span(1e-5, t, W * 1.03, 0.5, 0.866)
    assert abs(r["alpha_r"][-1] - truth[-1, 0]) < 4 * b


def test_ekf64_restarts_on_a_step():
    p = replace(bench.BASE, duration_s=12.0, step_at_s=6.1, step_rad=2e-5, seed=4)
    t, angle, truth = generate(p)
    r = ekf64(angle, 1e-3, W, 1e-5)
    # a large step (2 sigma): found at the next block end; the restart mean of a
    # block that straddles the change may need a second alarm to clean up
    assert 1 <= r["steps"] <= 2 and 6100 < r["step_at"][0] < 6100 + 2 * 500
    assert abs(r["alpha_r"][-1] - truth[-1, 0]) < 4 * crb_alpha_r_4p_span(
        1e-5, t[6100:], W, 0.5, 0.866)


try:
    HOSTSIM = find_hostsim()
except FileNotFoundError:  # pragma: no cover
    HOSTSIM = None


@pytest.mark.skipif(HOSTSIM is None, reason="plumb-hostsim not built")
def test_bench_track_smoke(tmp_path):
    assert bench.main(["--quick", "--scenarios", "track-ideal,track-step", "--track-seeds", "3",
                       "--no-throughput", "--hostsim", HOSTSIM, "--out", str(tmp_path)]) == 0
    md = (tmp_path / "bench.md").read_text()
    assert "## Frequency tracking (issue 10)" in md and "| track-step | lsq |" in md
    assert (tmp_path / "bench-track-ideal.png").stat().st_size > 10000
    rows = json.loads((tmp_path / "bench.json").read_text())["track_rows"]
    lsq = next(r for r in rows if r["scenario"] == "track-ideal" and r["estimator"] == "lsq")
    assert 0.5 < lsq["eff"] < 1.6 and lsq["n"] == 12
    ekf = [r for r in rows if r["estimator"] == "ekf"]
    if ekf:  # the simulator has the ekf
        assert all("pass" in r and r["target"] for r in ekf)
