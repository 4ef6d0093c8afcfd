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
