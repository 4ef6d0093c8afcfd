"""The frequency-tracking part of plumb-bench: bounds, the float64 EKF twin,
and a smoke run of the tracking scenarios."""
import json
from dataclasses import replace

import numpy as np
import pytest

from plumb_tools import bench
from plumb_tools.hostsim import find_hostsim, run_offline
from plumb_tools.model import crb_alpha_r, crb_alpha_r_4p, crb_alpha_r_4p_span, generate
from plumb_tools.recording import Recording, read_estimates, write_recording
from plumb_tools.refs import ekf64, ekf_block_len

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


def test_four_parameter_bound_unstable_is_the_fisher_information():
    """The hyperbolic model's bound against a finite-difference Fisher
    information of r + ac ch(w1 t) e^{-xi t} + as sh(w1 t) e^{-xi t}."""
    w, ac, as_, sigma = W * 1.02, 0.5e-6, 0.866e-6, 1e-5
    for xi, span in ((0.0, 600), (0.3, 800)):
        t = np.arange(span) * 1e-3

        def model(th):
            r, a, b, ww = th
            w1 = np.sqrt(ww * ww + xi * xi)
            return r + np.exp(-xi * t) * (a * np.cosh(w1 * t) + b * np.sinh(w1 * t))

        th0 = np.array([1e-3, ac, as_, w])
        jac = []
        for k in range(4):
            h = 1e-6 * abs(th0[k])
            e = np.zeros(4)
            e[k] = h
            jac.append((model(th0 + e) - model(th0 - e)) / (2 * h))
        jac = np.array(jac).T
        fd = sigma * np.sqrt(np.linalg.inv(jac.T @ jac)[0, 0])
        b = crb_alpha_r_4p_span(sigma, t, w, ac, as_, xi, "unstable")
        assert b == pytest.approx(fd, rel=1e-5)
        # w unknown costs, never gains; the amplitude's size and the time origin do not matter
        assert b > crb_alpha_r(sigma, span, 1e-3, w, xi, "unstable")
        assert crb_alpha_r_4p_span(sigma, t, w, 30 * ac, 30 * as_, xi, "unstable") == pytest.approx(b, rel=1e-6)
        t0 = 0.37   # the same signal with t = 0 moved: amplitudes at the new origin
        w1 = np.sqrt(w * w + xi * xi)
        a0 = np.exp(-xi * t0) * (ac * np.cosh(w1 * t0) + as_ * np.sinh(w1 * t0))
        b0 = np.exp(-xi * t0) * (ac * np.sinh(w1 * t0) + as_ * np.cosh(w1 * t0))
        assert crb_alpha_r_4p_span(sigma, t - t0, w, a0, b0, xi, "unstable") == pytest.approx(b, rel=1e-6)
    with pytest.raises(ValueError):
        crb_alpha_r_4p_span(sigma, t, w, ac, as_, 0.0, "inverted")


def unstable_record(seconds=1.3, seed=5, recage_at=None):
    """The track-unstable signal; with recage_at, the element is put back at
    that sample and a second, smaller unstable run starts there."""
    tr = next(t for t in bench.TRACKS if t.name == "track-unstable")
    p = replace(bench.track_params(tr), duration_s=seconds, seed=seed)
    t, angle, truth = generate(p)
    if recage_at is not None:
        q = replace(p, duration_s=seconds - recage_at / 1000, seed=seed + 1, amp=2e-6, phase_deg=-40.0)
        angle, truth = angle.copy(), truth.copy()
        angle[recage_at:], truth[recage_at:] = generate(q)[1:]
    return t, angle, truth


def test_ekf64_unstable_parks_and_starts_again():
    t, angle, truth = unstable_record(2.5, recage_at=1200)
    r = ekf64(angle, 1e-3, W, 1e-5, eq="unstable")
    b = ekf_block_len(W, 1e-3, "unstable")
    assert b == 80 and ekf_block_len(W, 1e-3) == 500
    assert r["steps"] == 0 and r["divergences"] == 0
    # out of the interval near 0.98 s (A 1e-6 e^{w t}), held until the re-caged sample
    i = r["range_at"][0]
    assert 950 < i < 1000 and r["reentered_at"] == [1200] and len(r["range_at"]) == 2
    assert not r["valid"][i:1200].any() and np.all(r["alpha_r"][i:1200] == r["alpha_r"][i])
    # the new run: warm-up, acquisition, valid again a block and VALID_AFTER later, near the truth
    assert r["acquired_at"][-1] >= 1200 + b - 1
    fv = 1200 + np.argmax(r["valid"][1200:])
    assert r["valid"][fv] and fv >= r["acquired_at"][-1] + b + 24
    k = r["range_at"][1] - 1
    assert abs(r["alpha_r"][k] - truth[k, 0]) < 4 * crb_alpha_r_4p_span(
        1e-5, t[1200:k + 1], W * 1.02, 2e-6 * np.sin(np.deg2rad(-40)), 2e-6 * np.cos(np.deg2rad(-40)),
        equilibrium="unstable")
    # the stable equilibrium never parks: out of range at the peaks, the filter runs on
    ps = replace(bench.BASE, duration_s=4.0, amp=0.25, seed=2)
    ts, xs, trs = generate(ps)
    rs = ekf64(xs, 1e-3, W, 1e-5)
    assert rs["range_at"] == [] and not rs["parked"]
    av = np.abs(xs - trs[:, 0])[2500:]
    assert not rs["valid"][2500:][av > 0.21].any() and rs["valid"][2500:][av < 0.19].all()
    late = rs["alpha_r"][-500:]
    assert np.ptp(late) > 0 and abs(late[-1] - trs[-1, 0]) < 1e-5


def test_track_unstable_judged_times():
    """Judged inside the valid interval of every row: after the ekf's warm-up
    block, acquisition and valid-after; before the fixed-point row's ADC rails
    and the range exit; lsq's window inside the record; the record itself
    runs past the interval."""
    tr = next(t for t in bench.TRACKS if t.name == "track-unstable")
    assert tr.unstable and tr.window == 250 and tr.verdict_from <= min(tr.checkpoints)
    assert set(tr.rows) == {"ekf", "ekf-q31", "kf", "lsq"}
    p = bench.track_params(tr)
    t = np.arange(int(round(p.duration_s * bench.RATE))) / bench.RATE
    av = np.abs(bench.alpha_v_true(p, t))
    vmax = 0.2
    b = ekf_block_len(W, 1e-3, "unstable")
    first_valid = (2 * b + 25) / bench.RATE          # warm-up, then valid one block + 25 later
    out = np.argmax(av > vmax) / bench.RATE
    rails = np.argmax(bench.at_rails(p.alpha_r + bench.alpha_v_true(p, t))) / bench.RATE
    assert 0.9 < rails < out < 1.05 < p.duration_s
    assert all(first_valid < c < rails - 0.05 for c in tr.checkpoints)
    assert all(c * bench.RATE >= tr.window for c in tr.checkpoints)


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


@pytest.mark.skipif(HOSTSIM is None, reason="plumb-hostsim not built")
@pytest.mark.parametrize("est", ["ekf", "ekf-q31"])
def test_ekf64_unstable_twin_matches_the_firmware(tmp_path, est):
    """One unstable record that leaves the interval, is re-caged and leaves it
    again: the float64 twin and the firmware park on the same samples, start
    again on the same one, are valid on the same samples and differ by far
    less than the bound (ekf-q31: on the same ADC codes, the app rejecting
    those at the rails)."""
    t, angle, truth = unstable_record(2.5, recage_at=1200)
    path = str(tmp_path / "u.csv")
    write_recording(path, Recording(t, angle, truth))
    fixed = est == "ekf-q31"
    run_offline(HOSTSIM, path, path + ".out", est, 2.0, 1e-5, equilibrium="unstable",
                **({"lsb_rad": bench.TRACK_LSB} if fixed else {}))
    e = read_estimates(path + ".out")
    x = bench.fixed_input(angle) if fixed else angle.astype(np.float32).astype(np.float64)
    good = ~bench.at_rails(angle) if fixed else np.ones(len(angle), dtype=bool)

    def twin(seg):
        r = ekf64(seg, 1e-3, W, 1e-5, eq="unstable")
        return r["alpha_r"], r["valid"], r

    ra, rv, runs = bench.on_good(twin, x, good)
    v = e["valid"] > 0
    assert np.array_equal(v, rv) and v[600] and v[2000]
    if fixed:   # the rails come first (0.084 rad < alpha_v_max): rejected, no estimate
        assert len(runs) == 2 and not any(r["range_at"] for _, r in runs)
        assert np.isnan(e["alpha_r"][~good]).all() and bench.parked_at(e) is None
    else:       # parked at the first exit, started again at the re-caged sample
        r = runs[0][1]
        assert r["reentered_at"] == [1200] and bench.parked_at(e) == r["range_at"][1]
        assert np.all(e["alpha_r"][r["range_at"][0]:1200] == e["alpha_r"][r["range_at"][0]])
    d = e["alpha_r"][v] - ra[v]
    bound = crb_alpha_r_4p_span(1e-5, t[:800], W * 1.02, 0.5e-6, 0.866e-6, equilibrium="unstable")
    assert np.sqrt(np.mean(d * d)) < 0.03 * bound


@pytest.mark.skipif(HOSTSIM is None, reason="plumb-hostsim not built")
def test_bench_track_unstable_smoke(tmp_path):
    assert bench.main(["--scenarios", "track-unstable", "--track-seeds", "3", "--no-throughput",
                       "--hostsim", HOSTSIM, "--out", str(tmp_path)]) == 0
    md = (tmp_path / "bench.md").read_text()
    assert "| track-unstable | ekf |" in md and "Range exit (track-unstable), ekf:" in md
    assert (tmp_path / "bench-track-unstable.png").stat().st_size > 10000
    rows = json.loads((tmp_path / "bench.json").read_text())["track_rows"]
    ekf = next(r for r in rows if r["estimator"] == "ekf")
    assert [q["at"] for q in ekf["per_eval"]] == ["0.4 s", "0.6 s", "0.8 s"]
    assert ekf["range"]["range_frac"] == 1.0 and ekf["range"]["valid_off_after_frac"] == 1.0
    assert 0.95 < ekf["range"]["range_at_s_median"] < 1.0
    assert ekf["fw_range_at"] == ekf["ref_range_at"] and ekf["num_ratio"] < 0.05
    q31 = next(r for r in rows if r["estimator"] == "ekf-q31")
    assert 0.9 < q31["range"]["rails_at_s_median"] < ekf["range"]["range_at_s_median"]
    assert q31["range"]["valid_off_after_frac"] == 1.0
