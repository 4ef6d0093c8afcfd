# Issue 10, item "unstable equilibrium end to end ... with a clear status
# when the state leaves it": plumb-hostsim offline --estimator ekf|ekf-q31
# --equilibrium unstable on a recording whose state grows out of the
# linear model's interval.
# How it showed: the filters ran on beyond the model. ekf: `cov_resets 10`
# and alpha_r of -1.5e6 rad by the end (valid 0, but nothing said why);
# ekf-q31 (its codes clipped at 0.084 rad): `steps 25`, `nis 23.7`, w
# clamped at -50 % (`w_hz 1.00000003`): false step alarms and a false
# frequency counted as if the instrument had done it. The estimates CSV had
# no status beyond `valid`.
# Fix: for the unstable equilibrium the ekf parks when |alpha_v| leaves
# alpha_v_max (ekf-q31 also on a clipped input code): it holds its state,
# outputs RANGE alone until the angle is back within alpha_v_max of the
# alpha_r it holds, counts `range_exits`; the estimates CSV has a `flags`
# column (PLUMB_EST_* bits) and the --stats ekf line range_exits / parked.
from __future__ import annotations

import re

import numpy as np
import pytest

from plumb_tools import gen
from plumb_tools.hostsim import find_hostsim, run_offline
from plumb_tools.recording import EST_FLAGS, read_estimates, read_recording

try:
    HOSTSIM = find_hostsim()
except FileNotFoundError:  # pragma: no cover
    HOSTSIM = None

RANGE, SAT = EST_FLAGS["out_of_range"], EST_FLAGS["saturated"]
BAD = EST_FLAGS["step"] | EST_FLAGS["diverged"]


@pytest.mark.skipif(HOSTSIM is None, reason="plumb-hostsim not built")
@pytest.mark.parametrize("estimator,lsb", [("ekf", None), ("ekf-q31", None), ("ekf-q31", 1e-7)])
def test_unstable_ekf_parks_out_of_range(tmp_path, estimator, lsb):
    rec = tmp_path / "u.csv"
    assert gen.main(["unstable", "-o", str(rec), "--duration-s", "3", "--amp", "1e-6",
                     "--omega-offset-pct", "2", "--seed", "5"]) == 0
    out = tmp_path / "e.csv"
    opts = {"lsb_rad": lsb} if lsb else {}
    err = run_offline(HOSTSIM, str(rec), str(out), estimator, 2.0, 1e-5, stats=True,
                      equilibrium="unstable", **opts)
    m = re.search(rf"^  {estimator}: steps (\d+) divergences (\d+) .* range_exits (\d+) parked ([01])$",
                  err, re.M)
    assert m, err
    assert (int(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))) == (0, 0, 1, 1), err
    f = re.search(r"nonfinite_estimates (\d+) cov_resets (\d+)", err)
    assert f and f.groups() == ("0", "0"), err

    e = read_estimates(str(out))
    r = read_recording(str(rec))
    flags = e["flags"].astype(np.int64)
    assert not np.any(flags & BAD)
    first = int(np.flatnonzero(flags & RANGE)[0])
    # from the exit on: RANGE alone (saturated where the codes clip), never
    # valid; once the codes reach the converter's rails the sensor checks
    # reject the samples before the estimator (rejected, then sensor fault:
    # docs/faults.md), a status of its own
    after = flags[first:]
    rejected = (after & EST_FLAGS["rejected"]) != 0
    assert np.all((after[~rejected] & ~SAT) == RANGE)
    assert np.all(rejected[np.argmax(rejected):]) if rejected.any() else True
    assert not np.any(e["valid"][first:])
    # the exit where the model's interval (0.2 rad) or the converter ends
    # (ekf-q31 fed angles: the default lsb 1e-8 rad, 2^23 codes = 0.084 rad,
    # a clipped code parks it; --lsb-rad 1e-7: full scale 0.84 rad)
    limit = 0.2 if estimator == "ekf" or lsb else 2 ** 23 * 1e-8
    osc = np.abs(r.angle - r.truth[:, 0])
    assert osc[first] > 0.9 * limit and np.all(osc[:first - 5] < 1.02 * limit)
    # before it: valid and right
    v = np.flatnonzero(e["valid"][:first] > 0)
    assert len(v) > 400
    assert np.max(np.abs(e["alpha_r"][v[-100:]] - r.truth[v[-100:], 0])) < 2e-5


# Found by the benchmark of the same item: from an initial oscillation of
# about 3e-5 rad up (3 sigma_0), the unstable ekf was never valid inside
# the interval. How it showed: `acquired 0` and no valid row before RANGE
# (A = 1e-4: the state leaves 0.2 rad at 0.62 s). Why: the acquisition
# rules wait for P_ww (u^2 + v^2) T^2 <= (0.1 sigma_0)^2 or for var(w) to
# stop falling, but with the amplitude growing e-fold per block var(w)
# falls as 1/amplitude^2 for ever and the product has a floor above
# 0.1 sigma_0. Fix (ekf.h "Start-up"): unstable, the first rule at
# max(reopen_frac, 1) sigma_0 and the 3 % rule on the product.
@pytest.mark.skipif(HOSTSIM is None, reason="plumb-hostsim not built")
@pytest.mark.parametrize("estimator", ["ekf", "ekf-q31"])
def test_unstable_ekf_acquires_a_larger_oscillation(tmp_path, estimator):
    rec = tmp_path / "u.csv"
    assert gen.main(["unstable", "-o", str(rec), "--duration-s", "1", "--amp", "1e-4",
                     "--omega-offset-pct", "2", "--seed", "3"]) == 0
    out = tmp_path / "e.csv"
    err = run_offline(HOSTSIM, str(rec), str(out), estimator, 2.0, 1e-5, stats=True,
                      equilibrium="unstable", lsb_rad=1e-7)
    assert re.search(rf"^  {estimator}: .* acquired 1 range_exits 1 parked 1$", err, re.M), err
    e, r = read_estimates(str(out)), read_recording(str(rec))
    flags = e["flags"].astype(np.int64)
    first = int(np.flatnonzero(flags & RANGE)[0])
    v = np.flatnonzero(e["valid"][:first] > 0)
    assert len(v) > 80, (len(v), first)
    assert np.sqrt(np.mean((e["alpha_r"][v] - r.truth[v, 0]) ** 2)) < 1e-5


def _growing(n, seed):
    """alpha_r 1e-3 rad and an unstable oscillation from 1e-6 rad (w 2 %
    off the nominal 2 Hz) at 1 kHz, n samples: t, the oscillation, noise."""
    t = np.arange(n) / 1000.0
    noise = 1e-5 * np.random.default_rng(seed).standard_normal(n)
    return t, 1e-6 * np.cosh(2 * np.pi * 2.0 * 1.02 * t), noise


def _run(tmp_path, t, osc, angle, estimator, **opts):
    """offline on `angle`, the truth alpha_r 1e-3 rad and the oscillation osc."""
    from plumb_tools.recording import Recording, write_recording
    rec, out = tmp_path / "r.csv", tmp_path / "e.csv"
    truth = np.column_stack([np.full(len(t), 1e-3), osc, np.zeros(len(t))])
    write_recording(str(rec), Recording(t, angle, truth))
    err = run_offline(HOSTSIM, str(rec), str(out), estimator, 2.0, 1e-5, stats=True,
                      equilibrium="unstable", **opts)
    m = re.search(rf"^  {estimator}: .* range_exits (\d+) parked ([01])$", err, re.M)
    assert m, err
    return read_estimates(str(out)), int(m.group(1)), int(m.group(2))


# Found by review of the park: the app restarts the estimator on the first
# good sample after rejected ones, and that restart un-parked the filter.
# How it showed: an element that fell past the converter's rails (lsb
# 1e-7 rad: 0.84 rad) and came to rest at 0.5 rad, then 0.3 rad: the
# restart parked again at once with alpha_r 0.25 (0.5 split between
# alpha_r and u), range_exits 2, and from 0.3 rad the ekf published a valid
# alpha_r of 0.3 rad for 4806 samples. Fix: a reset keeps a parked filter
# parked (its new run starts when the angle is back within alpha_v_max of
# the alpha_r it holds).
@pytest.mark.skipif(HOSTSIM is None, reason="plumb-hostsim not built")
@pytest.mark.parametrize("estimator", ["ekf", "ekf-q31"])
def test_rejected_samples_do_not_unpark(tmp_path, estimator):
    t, osc, noise = _growing(8000, 7)
    grow = np.flatnonzero(osc > 1.2)[0]          # past the rails for a while
    osc[grow + 200:grow + 1700] = 0.5            # at rest on a stop
    osc[grow + 1700:] = 0.3
    angle = 1e-3 + osc + noise
    angle[grow:grow + 200] = 1.2
    e, exits, parked = _run(tmp_path, t, osc, angle, estimator, lsb_rad=1e-7)
    flags = e["flags"].astype(np.int64)
    first = int(np.flatnonzero(flags & RANGE)[0])
    assert (exits, parked) == (1, 1)
    assert not np.any(e["valid"][first:])
    good = (flags[first:] & EST_FLAGS["rejected"]) == 0
    assert np.all(flags[first:][good] & RANGE)


# Found by review of the park: the alpha_r held was the one after the
# sample that left, so one glitch early in a run (0.3 rad at sample 10,
# alpha_r and u barely separated yet) left alpha_r at -1.8 rad and the
# filter parked for the whole run while the element sat at 1e-3 rad.
# Fix: the held alpha_r is the one from before that sample; the next good
# sample is back within alpha_v_max of it and starts a new run.
@pytest.mark.skipif(HOSTSIM is None, reason="plumb-hostsim not built")
@pytest.mark.parametrize("estimator", ["ekf", "ekf-q31"])
def test_a_glitch_parks_for_one_sample(tmp_path, estimator):
    t, osc, noise = _growing(1000, 8)
    angle = 1e-3 + osc + noise
    angle[10] = 0.3
    e, exits, parked = _run(tmp_path, t, osc, angle, estimator, lsb_rad=1e-7)
    flags = e["flags"].astype(np.int64)
    assert np.flatnonzero(flags & RANGE).tolist() == [10]
    assert (exits, parked) == (1, 0)
    v = np.flatnonzero(e["valid"] > 0)
    assert len(v) > 500
    assert np.max(np.abs(e["alpha_r"][v[-100:]] - 1e-3)) < 2e-5


# Found by review of the same item: the status existed for the ekf alone.
# How it showed: with --equilibrium unstable, kf, lsq and adaline (and
# their q31 variants up to the rails) kept valid on every sample after the
# state left 0.2 rad (517 of 517), alpha_r off by 0.10 rad (kf) and
# 1.49 rad (lsq, adaline), no flag set. Fix: the app's range guard parks
# every estimator without a range check of its own (app.c range_guard):
# the angle beyond PLUMB_LINEAR_RANGE_RAD of the last valid alpha_r shows
# that record with RANGE alone until the angle is back.
@pytest.mark.skipif(HOSTSIM is None, reason="plumb-hostsim not built")
@pytest.mark.parametrize("estimator", ["kf", "lsq", "adaline", "kf-q31", "lsq-q31", "adaline-q31"])
def test_every_estimator_parks_out_of_range(tmp_path, estimator):
    rec = tmp_path / "u.csv"
    assert gen.main(["unstable", "-o", str(rec), "--duration-s", "1.6", "--amp", "1e-6",
                     "--omega-offset-pct", "0", "--seed", "4"]) == 0
    out = tmp_path / "e.csv"
    opts = {"lsb_rad": 1e-7} if estimator.endswith("-q31") else {}
    run_offline(HOSTSIM, str(rec), str(out), estimator, 2.0, 1e-5, equilibrium="unstable",
                window=250, **opts)
    e, r = read_estimates(str(out)), read_recording(str(rec))
    flags = e["flags"].astype(np.int64)
    first = int(np.flatnonzero(flags & RANGE)[0])
    osc = np.abs(r.angle - r.truth[:, 0])
    assert 0.19 < osc[first] < 0.3, osc[first]
    after = flags[first:]
    rejected = (after & EST_FLAGS["rejected"]) != 0
    assert np.all((after[~rejected] & ~SAT) == RANGE)
    assert not np.any(e["valid"][first:])
    v = np.flatnonzero(e["valid"][:first] > 0)
    assert len(v) > 200
    assert np.max(np.abs(e["alpha_r"][v[-50:]] - r.truth[v[-50:], 0])) < 1e-4
    # the held estimate is the last valid one
    assert e["alpha_r"][first] == e["alpha_r"][v[-1]]
