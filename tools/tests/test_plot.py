"""plumb-plot from a CAN log and from an estimates CSV: a non-empty PNG with
the expected panels; clear errors. The time axis is the sample time (the
ESTIMATE_INFO sequence number times dt), not the receive time; the y scales
come from the valid estimates; the title names the estimator and the node.
The demo's figure: estimates on their own scale, the error against its
Cramer-Rao bound, the acceleration in m/s^2, coinciding estimators noted.
(The figures are inspected as matplotlib objects, not as pixels.)"""
from __future__ import annotations

import sys

import can
import numpy as np
import pytest

from plumb_tools import demo, plot
from plumb_tools.model import SignalParams, crb_alpha_r, generate
from plumb_tools.recording import Recording, write_recording

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_monitor import enc, write_log  # noqa: E402

DT = 1e-3
T0 = 1700000000.0


def write_can_log(path, rx, alpha_r, valid, seqs, estimator=1, node=0, status_at=None):
    """A CAN log written by python-can's own writer (by the file's name:
    .log candump, .csv python-can CSV, ...): per estimate ESTIMATE, OSC_STATE
    and ESTIMATE_INFO received at rx (+50 us each), seq as given;
    status_at: receive times of a STATUS page 0 with sensor_missing set."""
    msgs = []
    for t, a, v, s in zip(rx, alpha_r, valid, seqs):
        for j, (fid, data) in enumerate([
                enc("ESTIMATE", node, alpha_r=float(a), accel=float(9.80665 * a)),
                enc("OSC_STATE", node, alpha_c=3e-4, alpha_s=4e-4),
                enc("ESTIMATE_INFO", node, seq=int(s) & 0xFFFF, estimator=estimator, valid=int(v),
                    innovation=0.0)]):
            msgs.append(can.Message(timestamp=float(T0 + t + 5e-5 * j), arbitration_id=fid, data=data,
                                    is_extended_id=False, channel="vcan0"))
    for t in status_at or []:
        fid, data = enc("STATUS", node, page=0, mode=1, estimator=estimator, sensor_missing=1,
                        telemetry_divider=1)
        msgs.append(can.Message(timestamp=float(T0 + t), arbitration_id=fid, data=data,
                                is_extended_id=False, channel="vcan0"))
    msgs.sort(key=lambda m: m.timestamp)
    with can.Logger(str(path)) as w:
        for m in msgs:
            w.on_message_received(m)


def paced_rx(n, seed=1):
    """Receive times of n estimates of a 1 kHz node over a link that carries
    one every 1.5 ms (a backlog: 0.5 s late at sample 1000), with jitter."""
    rng = np.random.default_rng(seed)
    slot = np.empty(n)   # when the link is free for estimate i
    for i in range(n):
        slot[i] = max(i * DT + 0.002, slot[i - 1] + 1.5e-3 if i else 0.0)
    return np.maximum.accumulate(slot + rng.uniform(0, 2e-3, n))


def step_recording(path, n=2000, step_at=1000, before=1e-3, after=1.05e-3):
    t = np.arange(n) * DT
    r = np.where(np.arange(n) >= step_at, after, before)
    truth = np.column_stack([r, np.full(n, 3e-4), np.full(n, 4e-4)])
    write_recording(str(path), Recording(t, r + 3e-4 * np.cos(2 * np.pi * 2 * t), truth))
    return t, r


def crossing(x, y, level):
    x, y = np.asarray(x, float), np.asarray(y, float)
    i = np.flatnonzero(np.isfinite(y) & (y > level))[0]
    return x[i]


def lines(ax):
    return {ln.get_label(): ln for ln in ax.get_lines()}


def test_plot_log_and_csv(tmp_path, capsys):
    log = tmp_path / "run.log"
    write_log(log)
    assert plot.main([str(log)]) == 0
    png = tmp_path / "run.png"
    assert png.stat().st_size > 10000 and png.read_bytes()[:4] == b"\x89PNG"
    data, events = plot.from_log(str(log), 0, plot.DBC_PATH)
    labels = plot.plot(data, events, ["accel", "alpha_r", "amplitude", "innovation"],
                       str(tmp_path / "x.png"), "t")
    assert labels == ["acceleration, m/s²", "alpha_r, mrad", "oscillation amplitude, mrad",
                      "innovation, rad"]
    assert any("sensor missing" in what for _, what in events)
    csv = tmp_path / "est.csv"
    csv.write_text("t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2\n" +
                   "".join(f"{i*1e-3},{int(i > 5)},{1e-3},{1e-4},{2e-4},{9.8e-3}\n" for i in range(50)))
    assert plot.main([str(csv), "alpha_r", "-o", str(tmp_path / "e.png")]) == 0
    assert (tmp_path / "e.png").stat().st_size > 5000


def test_plot_errors(tmp_path, capsys):
    assert plot.main([str(tmp_path / "none.log")]) == 1
    assert "no such file" in capsys.readouterr().err
    csv = tmp_path / "e.csv"
    csv.write_text("t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2\n0,1,0,0,0,0\n")
    assert plot.main([str(csv), "innovation"]) == 2
    assert "unknown signal 'innovation'" in capsys.readouterr().err
    log = tmp_path / "run.log"
    write_log(log)
    assert plot.main([str(log), "--rate-hz", "0"]) == 2
    assert "--rate-hz must be > 0" in capsys.readouterr().err


def test_log_time_is_sample_time_not_receive_time(tmp_path, capsys):
    """A step in the truth and the same step in the estimates line up within
    a sample period although the link delivers them 0.5 s late (a backlog
    that grows, plus jitter): x is seq * dt, dt from the truth recording."""
    rec = tmp_path / "rec.csv"
    t, r = step_recording(rec)
    rx = paced_rx(len(t))
    assert 0.45 < rx[1000] - t[1000] < 0.6           # the defect's 0.5 s
    log = tmp_path / "run.log"
    write_can_log(log, rx, r, t >= 0.1, np.arange(len(t)), status_at=[rx[1500] + 0.01])
    assert plot.main([str(log), "alpha_r", "--truth", str(rec), "-o", str(tmp_path / "r.png")]) == 0
    assert "dt 1 ms, the truth recording's t_s" in capsys.readouterr().out

    from plumb_tools.recording import read_recording
    rd = read_recording(str(rec))
    data, events = plot.from_log(str(log), 0, plot.DBC_PATH, truth_dt=rd.dt)
    fig = plot.figure(data, events, ["alpha_r"], "t", truth=(rd.t - rd.t[0], rd.truth[:, 0]))
    ax = fig.axes[0]
    ln = lines(ax)
    mid = 1.025  # mrad, halfway up the step
    t_est = crossing(*ln["alpha_r"].get_data(), mid)
    t_truth = crossing(*ln["truth"].get_data(), mid)
    assert t_truth == pytest.approx(1.0)
    assert abs(t_est - t_truth) <= 1.5 * DT
    assert "sample time" in ax.get_xlabel() and "truth recording" in ax.get_xlabel()
    # the STATUS event sits at the sample time of the estimate received last before it
    (te, what), = [e for e in events if e[1] == "sensor missing"]
    last = np.searchsorted(rx + 1e-4, rx[1500] + 0.01, side="right") - 1
    assert last > 1500 and te == pytest.approx(last * DT)
    # the receive time is kept (and is what the old x axis was)
    assert data["t_rx"][1000] - data["t_rx"][0] > 0.4


def test_dt_from_rate_or_fitted(tmp_path):
    """Without --truth: dt from --rate-hz, else fitted to the receive times
    (a constant delay and jitter do not bias it); the x label says which."""
    n = 3000
    rng = np.random.default_rng(3)
    rx = 0.3 + np.arange(n) * 1.024e-3 + rng.uniform(0, 3e-3, n)   # the board's 976.5625 Hz
    log = tmp_path / "b.log"
    write_can_log(log, np.maximum.accumulate(rx), np.full(n, 1e-3), np.ones(n), np.arange(n) + 100)
    data, _ = plot.from_log(str(log), 0, plot.DBC_PATH)
    assert data["meta"]["dt"] == pytest.approx(1.024e-3, rel=2e-3)
    assert data["meta"]["dt_source"] == "fitted to the receive times"
    assert data["t"][0] == pytest.approx(100 * data["meta"]["dt"])  # sample 0 is t = 0
    data, _ = plot.from_log(str(log), 0, plot.DBC_PATH, rate_hz=976.5625)
    assert data["meta"]["dt"] == 1.024e-3 and data["meta"]["dt_source"] == "--rate-hz"
    fig = plot.figure(data, [], ["alpha_r"], "t")
    assert "1.024 ms" in fig.axes[0].get_xlabel() and "--rate-hz" in fig.axes[0].get_xlabel()


def test_sequence_numbers_unwrap(tmp_path):
    assert list(plot.unwrap_seq([65534, 65535, 0, 1, 5])) == [65534, 65535, 65536, 65537, 65541]
    n = 200
    seqs = (65500 + np.arange(n)) % 65536
    log = tmp_path / "w.log"
    write_can_log(log, np.arange(n) * DT, np.full(n, 1e-3), np.ones(n), seqs)
    data, _ = plot.from_log(str(log), 0, plot.DBC_PATH, rate_hz=1000)
    assert np.allclose(np.diff(data["t"]), DT)


def test_y_limits_from_valid_estimates(tmp_path):
    """A huge ramp before the estimate is valid does not set the scale."""
    n = 1000
    a = np.where(np.arange(n) < 300, np.arange(n) * 0.5, 1e-3 + 1e-6 * np.sin(np.arange(n) / 50))
    log = tmp_path / "ramp.log"
    write_can_log(log, np.arange(n) * DT, a, np.arange(n) >= 300, np.arange(n))
    data, events = plot.from_log(str(log), 0, plot.DBC_PATH, rate_hz=1000)
    fig = plot.figure(data, events, ["accel", "alpha_r"], "t")
    acc, ar = fig.axes
    assert ar.get_ylabel() == "alpha_r, mrad"
    lo, hi = ar.get_ylim()
    assert 0.99 < lo < 0.999 and 1.001 < hi < 1.01          # mrad: the valid 1e-3 +- 1e-6 rad
    lo, hi = acc.get_ylim()
    assert 9.7e-3 < lo < 9.8e-3 and 9.81e-3 < hi < 9.9e-3   # m/s^2
    assert "not valid yet" in lines(ar)                     # the ramp is drawn, in grey
    # an estimates CSV: its valid column
    csv = tmp_path / "e.csv"
    csv.write_text("t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2\n" + "".join(
        f"{i * 1e-3},{int(i >= 300)},{float(a[i])!r},1e-4,2e-4,{float(9.80665 * a[i])!r}\n" for i in range(n)))
    data, events = plot.from_csv(str(csv))
    lo, hi = plot.figure(data, events, ["alpha_r"], "t").axes[0].get_ylim()
    assert 0.99 < lo < 0.999 and 1.001 < hi < 1.01


def test_title_names_estimator_and_node(tmp_path, monkeypatch):
    seen = {}
    monkeypatch.setattr(plot, "plot", lambda data, events, signals, out, title, truth=None:
                        seen.setdefault("title", title))
    log = tmp_path / "run.log"
    write_log(log, node=3)   # ESTIMATE_INFO estimator 4
    assert plot.main([str(log), "--node", "3"]) == 0
    assert "lsq-q31" in seen["title"] and "node 3" in seen["title"]
    # an estimates CSV: the estimator from the file name (or --estimator), no node
    csv = tmp_path / "est_kf-q31.csv"
    csv.write_text("t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2\n0,1,0,0,0,0\n0.001,1,0,0,0,0\n")
    seen.clear()
    assert plot.main([str(csv)]) == 0
    assert "kf-q31" in seen["title"] and "no node" in seen["title"]
    seen.clear()
    assert plot.main([str(csv), "--estimator", "ekf"]) == 0
    assert seen["title"].startswith("est_kf-q31.csv: ekf,")


def test_estimator_change_is_an_event_and_in_the_title(tmp_path):
    n = 100
    log = tmp_path / "sel.log"
    write_can_log(log, np.arange(n) * DT, np.full(n, 1e-3), np.ones(n), np.arange(n))
    lines_ = log.read_text().splitlines(keepends=True)
    log2 = tmp_path / "sel2.log"
    write_can_log(log2, 0.2 + np.arange(n) * DT, np.full(n, 1e-3), np.ones(n), 200 + np.arange(n),
                  estimator=6)
    (tmp_path / "both.log").write_text("".join(lines_) + log2.read_text())
    data, events = plot.from_log(str(tmp_path / "both.log"), 0, plot.DBC_PATH, rate_hz=1000)
    assert data["meta"]["estimators"] == ["lsq", "ekf"]
    assert ("estimator ekf" in [w for _, w in events])
    assert "lsq → ekf, node 0" in plot.title_of("both.log", data["meta"])


def test_python_can_csv_log_is_a_log(tmp_path, capsys):
    """A .csv with python-can's header is a CAN log (logio.is_can_log), not
    an estimates CSV."""
    n = 50
    log = tmp_path / "bus.csv"
    write_can_log(log, np.arange(n) * DT, np.full(n, 1e-3), np.ones(n), np.arange(n))
    assert plot.main([str(log), "--rate-hz", "1000", "-o", str(tmp_path / "b.png")]) == 0
    assert f"({n} estimates" in capsys.readouterr().out


# --- plumb-demo's figure ----------------------------------------------------

def demo_inputs():
    p = SignalParams(duration_s=3.0, omega_hz=2.0, alpha_r=2e-3, amp=5e-4, step_at_s=1.5,
                     step_rad=5e-5, sigma=1e-5, seed=4)
    t, angle, truth = generate(p)
    rec = Recording(t, angle, truth)
    rng = np.random.default_rng(5)
    ests = {}
    for name, start in (("kf", 120), ("lsq", 499), ("adaline", 499)):
        noise = rng.normal(0, 4e-7, len(t)) if name != "adaline" else ests["lsq"]["alpha_r"] - truth[:, 0]
        ar = truth[:, 0] + noise
        valid = (np.arange(len(t)) >= start).astype(float)
        ar = np.where(valid > 0, ar, 0.5 * np.arange(len(t)))   # a wild start-up, not valid
        ests[name] = {"t_s": t, "valid": valid, "alpha_r": ar, "alpha_c": truth[:, 1],
                      "alpha_s": truth[:, 2], "accel_mps2": 9.80665 * ar}
    return rec, ests


def test_demo_figure_error_against_bound_and_acceleration():
    rec, ests = demo_inputs()
    fig, ax = demo.figure(rec, ests, "demo", 2.0, 1e-5)
    try:
        # the error panel: estimate minus truth, in µrad, with the window's Cramer-Rao bound
        err = ax["error"]
        assert err.get_ylabel().startswith("alpha_r error, µrad")
        bound = crb_alpha_r(1e-5, 500, rec.dt, 2 * np.pi * 2.0) * 1e6
        band = [p for p in err.patches + err.collections if "Cramer-Rao bound, window K = 500" in
                str(p.get_label())]
        assert band, [str(p.get_label()) for p in err.patches + err.collections]
        ys = band[0].get_transform().transform(band[0].get_path().vertices)   # display coordinates
        ys = err.transData.inverted().transform(ys)[:, 1]                       # back to µrad
        assert max(ys) == pytest.approx(bound, rel=1e-6) and min(ys) == pytest.approx(-bound, rel=1e-6)
        kf = [ln for ln in err.get_lines() if ln.get_color() == "C0" and ln.get_linestyle() == "-"]
        x, y = kf[0].get_data()
        i = np.flatnonzero(np.isfinite(y))
        assert np.allclose(y[i], (ests["kf"]["alpha_r"] - rec.truth[:, 0])[i] * 1e6)
        assert any("kf's samples" in str(ln.get_label()) for ln in err.get_lines())
        # the acceleration: an m/s² axis on the alpha_r panel, S (alpha_r - alpha_0)
        acc = ax["accel"]
        assert acc in ax["alpha_r"].child_axes
        assert acc.get_ylabel().startswith("acceleration, m/s²")
        lo, hi = ax["alpha_r"].get_ylim()
        alo, ahi = acc.get_ylim()
        assert alo == pytest.approx(9.80665 * lo * 1e-3) and ahi == pytest.approx(9.80665 * hi * 1e-3)
        # the estimates on their own scale: alpha_r's, not the raw angle's (nor the start-up's)
        assert ax["alpha_r"].get_ylabel() == "alpha_r, mrad"
        assert hi - lo < 0.2 and lo > 1.9 and hi < 2.2
        assert not any(ln.get_label() in ests for ln in ax["angle"].get_lines())
        # lsq and adaline coincide: said on the plot, adaline dashed over lsq
        assert ax["notes"] and "lsq and adaline coincide" in ax["notes"][0]
        assert any("lsq and adaline coincide" in t.get_text() for t in ax["alpha_r"].texts)
        style = lines(ax["alpha_r"])
        assert style["adaline"].get_linestyle() != "-" and style["lsq"].get_linewidth() > \
            style["adaline"].get_linewidth()
        for a in fig.axes:
            assert "urad" not in a.get_ylabel()
    finally:
        import matplotlib.pyplot as plt
        plt.close(fig)


def test_demo_no_coincidence_note_when_estimators_differ():
    rec, ests = demo_inputs()
    ests["adaline"] = dict(ests["adaline"], alpha_r=ests["adaline"]["alpha_r"] + 3e-7)
    fig, ax = demo.figure(rec, ests, "demo", 2.0, 1e-5)
    import matplotlib.pyplot as plt
    plt.close(fig)
    assert ax["notes"] == []
