import filecmp
import json

import numpy as np
import pytest

from plumb_tools import gen
from plumb_tools.model import SignalParams, generate, oscillation
from plumb_tools.recording import read_recording


def test_same_seed_same_file_other_seed_other_noise(tmp_path):
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    args = ["--duration-s", "0.5"]
    assert gen.main(["ideal", "-o", str(a), "--seed", "5", *args]) == 0
    assert gen.main(["ideal", "-o", str(b), "--seed", "5", *args]) == 0
    assert gen.main(["ideal", "-o", str(c), "--seed", "6", *args]) == 0
    assert filecmp.cmp(a, b, shallow=False)
    ra, rc = read_recording(str(a)), read_recording(str(c))
    assert not np.array_equal(ra.angle, rc.angle)
    np.testing.assert_array_equal(ra.truth, rc.truth)


def test_csv_format(tmp_path):
    p = tmp_path / "r.csv"
    meta = tmp_path / "r.json"
    assert gen.main(["damped", "-o", str(p), "--duration-s", "0.25", "--meta", str(meta)]) == 0
    header = p.read_text().splitlines()[0]
    assert header == "t_s,angle_rad,true_alpha_r,true_alpha_c,true_alpha_s"
    r = read_recording(str(p))
    assert len(r.t) == 250
    # t_s spacing is exact enough for the runner's 1e-6 relative check
    d = np.diff(r.t)
    assert np.max(np.abs(d - r.dt)) <= 1e-9 * r.dt
    m = json.loads(meta.read_text())
    assert m["scenario"] == "damped" and m["params"]["xi"] == 0.2 and m["samples"] == 250


@pytest.mark.parametrize("name", list(gen.SCENARIOS))
def test_every_scenario_generates(tmp_path, name):
    p = tmp_path / f"{name}.csv"
    assert gen.main([name, "-o", str(p), "--duration-s", "0.3"]) == 0
    r = read_recording(str(p))
    assert np.all(np.isfinite(r.angle)) and r.truth.shape == (300, 3)


def test_bad_arguments_exit_2(tmp_path, capsys):
    p = tmp_path / "x.csv"
    assert gen.main(["ideal", "-o", str(p), "--duration-s", "0"]) == 2
    assert "at least 2 samples" in capsys.readouterr().err
    assert gen.main(["damped", "-o", str(p), "--xi", "100"]) == 2
    with pytest.raises(SystemExit) as e:
        gen.main(["nosuch", "-o", str(p)])
    assert e.value.code == 2
    assert not p.exists()


def test_ode_matches_small_angle_closed_form():
    """The sin(alpha_v) ODE at small amplitude is the linear solution to
    O(A^3): the relative difference is about A^2/16 over a few periods."""
    for amp in (1e-4, 1e-3):
        base = SignalParams(duration_s=3.0, amp=amp, xi=0.1, sigma=0.0)
        t = np.arange(3000) / 1000.0
        lin, ac_l, as_l = oscillation(base, t)
        p = SignalParams(**{**base.to_dict(), "nonlinear": True})
        non, ac_n, as_n = oscillation(p, t)
        # frequency shift of the pendulum: dw/w = -A^2/16 -> phase error w t A^2/16
        bound = amp * (2 * np.pi * 2.0 * 3.0 * amp ** 2 / 16.0) * 2 + 1e-13
        assert np.max(np.abs(non - lin)) < bound
        assert np.max(np.abs(ac_n - ac_l)) < bound


def test_ode_truth_is_consistent_at_large_amplitude():
    """With damping 0 the ODE conserves energy; the truth amplitudes rotate
    slowly (amplitude-dependent frequency) but keep their modulus ~A."""
    p = SignalParams(duration_s=2.0, amp=0.3, nonlinear=True, sigma=0.0)
    t, angle, truth = generate(p)
    x = angle - p.alpha_r
    w = 2 * np.pi * p.omega_hz
    # energy of the pendulum, from the signal's peaks
    assert abs(np.max(np.abs(x)) - 0.3) < 2e-3
    amp = np.hypot(truth[:, 1], truth[:, 2])
    assert np.all(np.abs(amp - 0.3) < 0.3 * 0.3 ** 2 / 4)
    assert w > 0


def test_quantisation_and_step():
    p = SignalParams(duration_s=1.0, sigma=0.0, lsb=1e-5)
    _, angle, _ = generate(p)
    np.testing.assert_allclose(angle / 1e-5, np.round(angle / 1e-5), atol=1e-6)
    p = gen.scenario_params("step", duration_s=2.0)
    _, _, truth = generate(p)
    assert truth[999, 0] == pytest.approx(1e-3) and truth[1000, 0] == pytest.approx(1.1e-3)


def test_truth_is_referenced_to_the_nominal_frequency():
    """w 2 % off: alpha_v = ac cos(w t) + as sin(w t) with the nominal w at
    every t, the amplitudes rotate at the 2 % difference, modulus kept."""
    p = SignalParams(duration_s=2.0, omega_offset_pct=2.0, sigma=0.0)
    t = np.arange(2000) / 1000.0
    x, ac, as_ = oscillation(p, t)
    w = 2 * np.pi * p.omega_hz
    np.testing.assert_allclose(ac * np.cos(w * t) + as_ * np.sin(w * t), x, atol=1e-15)
    np.testing.assert_allclose(np.hypot(ac, as_), p.amp, rtol=2.5e-2)
    rot = np.unwrap(np.arctan2(as_, ac))
    assert abs((rot[-1] - rot[0]) / (t[-1] - t[0]) + 0.02 * w) < 0.002 * w
