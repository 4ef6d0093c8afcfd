"""The tools against the real plumb-hostsim (PLUMB_HOSTSIM or the build tree)."""
import subprocess

import numpy as np
import pytest

from plumb_tools import demo, gen
from plumb_tools.hostsim import find_hostsim, run_offline
from plumb_tools.model import crb_alpha_r
from plumb_tools.recording import read_estimates, read_recording

try:
    HOSTSIM = find_hostsim()
except FileNotFoundError:  # pragma: no cover
    HOSTSIM = None
needs = pytest.mark.skipif(HOSTSIM is None, reason="plumb-hostsim not built")


@needs
def test_lsq_reaches_the_bound_on_the_ideal_model(tmp_path):
    rec = tmp_path / "i.csv"
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "20", "--seed", "9"]) == 0
    out = tmp_path / "e.csv"
    run_offline(HOSTSIM, str(rec), str(out), "lsq", 2.0, 1e-5, window=500)
    r, e = read_recording(str(rec)), read_estimates(str(out))
    v = e["valid"] > 0
    assert np.argmax(v) == 499
    # 39 independent windows: the RMS is within +-35 % of the bound (99.9 %)
    idx = np.arange(499, len(r.t), 500)
    rms = np.sqrt(np.mean((e["alpha_r"][idx] - r.truth[idx, 0]) ** 2))
    bound = crb_alpha_r(1e-5, 500, 1e-3, 2 * np.pi * 2.0)
    assert 0.65 < rms / bound < 1.35


@needs
def test_demo_runs_and_writes_a_plot(tmp_path, capsys):
    assert demo.main(["--hostsim", HOSTSIM, "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    for name in ("kf", "lsq", "adaline"):
        assert f"\n{name} " in text
    png = tmp_path / "demo.png"
    assert png.stat().st_size > 10000 and png.read_bytes()[:4] == b"\x89PNG"


@needs
def test_runner_reports_bad_input(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,angle_rad\n0,1\n0.001,x\n")
    p = subprocess.run([HOSTSIM, "offline", "--input", str(bad), "--output", str(tmp_path / "o"),
                        "--estimator", "kf", "--omega-hz", "1", "--sigma", "1e-5"],
                       capture_output=True, text=True)
    assert p.returncode == 3 and "bad.csv:3:" in p.stderr


@needs
def test_bench_smoke(tmp_path):
    """The benchmark runs end to end on a small subset and writes its files."""
    from plumb_tools import bench
    assert bench.main(["--quick", "--scenarios", "ideal,step", "--no-throughput",
                       "--hostsim", HOSTSIM, "--out", str(tmp_path)]) == 0
    md = (tmp_path / "bench.md").read_text()
    assert "| ideal | lsq |" in md and "| ideal | kf-q0 |" in md and "| step | kf |" in md
    assert (tmp_path / "bench.png").stat().st_size > 10000
    import json
    rows = json.loads((tmp_path / "bench.json").read_text())["rows"]
    lsq = next(r for r in rows if r["scenario"] == "ideal" and r["estimator"] == "lsq")
    assert 0.7 < lsq["eff"] < 1.3 and lsq["num_ratio"] < 0.1
    assert next(r for r in rows if r["scenario"] == "step" and r["estimator"] == "lsq")["settle_s"] < 1.0


EKF_LINE = (r"^  (ekf|ekf-q31): steps (\d+) divergences (\d+) w_hz (\S+) sd_w_hz (\S+) nis (\S+) "
            r"acquired ([01]) range_exits (\d+) parked ([01])$")


@needs
@pytest.mark.parametrize("estimator", ["ekf", "ekf-q31"])
def test_ekf_offline_and_its_stats_line(tmp_path, estimator):
    """--estimator ekf|ekf-q31 with --q-w and --step-threshold; --stats
    prints exactly one ekf line, in the format the benchmark parses."""
    import re
    rec = tmp_path / "i.csv"
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "4", "--seed", "3"]) == 0
    out = tmp_path / "e.csv"
    opts = {"lsb_rad": 1e-8} if estimator.endswith("-q31") else {}
    err = run_offline(HOSTSIM, str(rec), str(out), estimator, 2.0, 1e-5, stats=True,
                      q_w=1e-6, step_threshold=6, **opts)
    lines = [m for m in (re.match(EKF_LINE, ln) for ln in err.splitlines()) if m]
    assert len(lines) == 1, err
    m = lines[0]
    assert m.group(1) == estimator
    int(m.group(2)), int(m.group(3))
    for g in (4, 5, 6):
        float(m.group(g))
    e = read_estimates(str(out))
    assert len(e["valid"]) == len(read_recording(str(rec)).t)
    # no ekf line for another estimator
    err = run_offline(HOSTSIM, str(rec), str(out), "kf", 2.0, 1e-5, stats=True)
    assert not any(re.match(EKF_LINE, ln) for ln in err.splitlines())


@needs
def test_ekf_options_in_help_and_refused_values():
    for cmd in ("offline", "run"):
        h = subprocess.run([HOSTSIM, cmd, "--help"], capture_output=True, text=True).stdout
        assert "--q-w R" in h and "--step-threshold T" in h and "ekf-q31" in h
    p = subprocess.run([HOSTSIM, "offline", "--input", "x.csv", "--output", "y.csv", "--estimator",
                        "ekf", "--omega-hz", "2", "--sigma", "1e-5", "--q-w", "-1"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "--q-w must be >= 0" in p.stderr


@needs
@pytest.mark.parametrize("teacher", [None, "ekf"])
def test_offline_train_save_and_load_weights(tmp_path, teacher):
    """offline --train [--teacher ekf] --save-weights, then --weights on a
    held-out recording of the same instrument (w 2 % off the model): the
    loaded weights keep the trained accuracy; the image reads back in Python
    with the design it was made for (docs/calibration.md)."""
    from plumb_tools import weights
    tr, held = tmp_path / "t.csv", tmp_path / "h.csv"
    assert gen.main(["w-offset", "-o", str(tr), "--duration-s", "8", "--seed", "1",
                     "--alpha-r", "1e-3"]) == 0
    assert gen.main(["w-offset", "-o", str(held), "--duration-s", "4", "--seed", "2",
                     "--alpha-r", "2.5e-3", "--phase-deg", "120"]) == 0
    w = tmp_path / "w.bin"
    opts = dict(window=500, lsb_rad=1e-8, rate_hz=1000)
    err = run_offline(HOSTSIM, str(tr), str(tmp_path / "te.csv"), "adaline", 2.0, 1e-5,
                      train=True, teacher=teacher, save_weights=str(w), **opts)
    assert f"weights written to {w}: version 1" in err and ", trained" in err, err
    img = weights.read(str(w))
    assert img.trained and img.window == 500 and img.version == 1 and img.dt_s == 1e-3
    rh = read_recording(str(held))

    def held_rms(**extra):
        out = tmp_path / "he.csv"
        run_offline(HOSTSIM, str(held), str(out), "adaline", 2.0, 1e-5, **opts, **extra)
        e = read_estimates(str(out))
        v = e["valid"] > 0
        return float(np.sqrt(np.mean((e["alpha_r"][v] - rh.truth[v, 0]) ** 2)))

    untrained, loaded = held_rms(), held_rms(weights=str(w))
    assert loaded < 0.2 * untrained, (loaded, untrained)
    # a second training from the first one's weights: version 2
    err = run_offline(HOSTSIM, str(tr), str(tmp_path / "te.csv"), "adaline", 2.0, 1e-5,
                      train=True, teacher=teacher, weights=str(w), save_weights=str(w), **opts)
    assert "version 2," in err and weights.read(str(w)).version == 2


def test_est_flags_are_the_firmwares():
    """recording.EST_FLAGS and docs/formats.md's flags table carry the
    values of PLUMB_EST_* in firmware/include/plumb/types.h (the source)."""
    import pathlib
    import re
    from plumb_tools.recording import EST_FLAGS
    root = pathlib.Path(__file__).resolve().parents[2]
    src = (root / "firmware/include/plumb/types.h").read_text()
    fw = {}
    for name, shift, hexv in re.findall(r"PLUMB_EST_(\w+) = (?:1u << (\d+)|0x([0-9A-Fa-f]+)u)", src):
        fw[name] = 1 << int(shift) if shift else int(hexv, 16)
    names = {"NOTARGET": "no_target", "RANGE": "out_of_range"}
    assert {names.get(k, k.lower()): v for k, v in fw.items()} == EST_FLAGS
    doc = (root / "docs/formats.md").read_text()
    rows = dict((n, int(v)) for v, n in re.findall(r"^\| \d+ \| (\d+) \| (\w+) \|", doc, re.M))
    assert rows == EST_FLAGS
