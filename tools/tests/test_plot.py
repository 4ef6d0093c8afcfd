"""plumb-plot from a candump log and from an estimates CSV: a non-empty PNG
with the expected panels; clear errors."""
from __future__ import annotations

import sys


from plumb_tools import plot

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_monitor import write_log  # noqa: E402


def test_plot_log_and_csv(tmp_path, capsys):
    log = tmp_path / "run.log"
    write_log(log)
    assert plot.main([str(log)]) == 0
    png = tmp_path / "run.png"
    assert png.stat().st_size > 10000 and png.read_bytes()[:4] == b"\x89PNG"
    data, events = plot.from_log(str(log), 0, plot.DBC_PATH)
    labels = plot.plot(data, events, ["accel", "alpha_r", "amplitude", "innovation"],
                       str(tmp_path / "x.png"), "t")
    assert labels == ["acceleration, m/s^2", "alpha_r, rad", "oscillation amplitude, rad",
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
