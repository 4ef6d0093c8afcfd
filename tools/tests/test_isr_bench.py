"""plumb-isr-bench's verdicts on a console it did not run: a spike, a row
above the cost model and a missing image are failures with their own exit
status (the QEMU run itself: test_board_qemu.py)."""
from __future__ import annotations

from plumb_tools import isr_bench

CONSOLE = """BENCH calibration 5.952 instructions per SysTick tick
BENCH harness 4.0
BENCH model safety 120 overhead 600
BENCH part sincos_q31 98 dline_push 49 dot3_f32(64) 409
BENCH row kf 64 256 5601 5912 239 1440 200
BENCH row lsq 512 1024 26567 26626 3 13220 360
BENCH row adaline-q31+train 512 1024 90542 90613 4 27336 230
BENCH skip kf-q31+steady 512 gains not steady within 400000 samples
BENCH isr lsq 512 1024 28000 28100 14000
BENCH check adaline-q31 64 1f8688fe
BENCH check adaline-q31 512 236f351a
BENCH DONE
"""


def test_parse_and_table():
    b = isr_bench.parse(CONSOLE)
    assert abs(b.cal - 5.952) < 1e-9 and b.harness == 4.0 and b.overhead == 600
    assert [(r.name, r.k, r.n) for r in b.rows] == [("kf", 64, 256), ("lsq", 512, 1024),
                                                   ("adaline-q31+train", 512, 1024)]
    r = b.rows[1]
    assert r.mean == 2656.7 and r.max == 2662.6 and r.cpi == 3.6 and r.bound == 13220
    assert abs(r.cycles - 2662.6 * 3.6) < 1e-6
    assert b.skipped == [("kf-q31+steady", 512, "gains not steady within 400000 samples")]
    assert not isr_bench.failures(b)
    t = isr_bench.table(b)
    # 1 kHz and 4 kHz shares at 168 MHz, the bound, whether it fits half of 4 kHz
    assert "| lsq | 512 | 2657 | 2663 | 1.002 | 9585 | 5.7 | 22.8 | 13220 | yes |" in t
    assert "| adaline-q31+train | 512 | 9054 | 9061 | 1.001 | 20841 | 12.4 | 49.6 | 27336 | no |" in t
    assert "ISR max" in t and "Not measured: kf-q31+steady at K = 512" in t


def test_spike_and_stale_model_fail(tmp_path, monkeypatch, capsys):
    spiky = CONSOLE.replace("BENCH row lsq 512 1024 26567 26626", "BENCH row lsq 512 1024 26567 34000")
    f = isr_bench.failures(isr_bench.parse(spiky))
    assert any("spike" in m for m in f), f
    stale = CONSOLE.replace("26626 3 13220 360", "26626 3 9000 360")
    f = isr_bench.failures(isr_bench.parse(stale))
    assert any("cost model" in m for m in f), f
    monkeypatch.setattr(isr_bench, "run", lambda elf, timeout: isr_bench.parse(spiky))
    assert isr_bench.main([]) == 1
    assert "FAIL lsq K=512" in capsys.readouterr().err
    monkeypatch.setattr(isr_bench, "run", lambda elf, timeout: isr_bench.parse(CONSOLE))
    assert isr_bench.main(["--json", str(tmp_path / "b.json")]) == 0
    assert (tmp_path / "b.json").exists()


def test_missing_image_is_exit_3(tmp_path, capsys):
    assert isr_bench.main(["--elf", str(tmp_path / "none.elf")]) == 3
    assert "plumb-isr-bench:" in capsys.readouterr().err


def test_nlms_check_compares_digests():
    b = isr_bench.parse(CONSOLE)
    assert b.checks == {64: "1f8688fe", 512: "236f351a"}
    assert not isr_bench.check_failures(b, {64: "1f8688fe", 512: "236f351a"})
    bad = isr_bench.check_failures(b, {64: "1f8688fe", 512: "00000000"})
    assert len(bad) == 1 and "K=512" in bad[0]


def test_ekf_targets_beside_the_figures():
    """The ekf rows carry their worst-case targets (700 / 1000 instructions):
    shown in the last column, "over" when the maximum exceeds it, and a row
    over its target fails the bench (regression: the ekf-q31 worst case was
    1038 before the covariance update was written out)."""
    console = CONSOLE.replace("BENCH DONE\n", "BENCH row ekf 64 256 6500 6900 17 1680 200\n"
                              "BENCH row ekf-q31 64 256 9000 10100 3 2400 200\nBENCH DONE\n")
    b = isr_bench.parse(console)
    t = isr_bench.table(b)
    assert "target (max) |" in t.splitlines()[0]
    ekf = next(ln for ln in t.splitlines() if ln.startswith("| ekf | 64 |"))
    assert ekf.endswith(" 700 |")
    q = next(ln for ln in t.splitlines() if ln.startswith("| ekf-q31 | 64 |"))
    assert q.endswith(" 1000 over |")
    assert next(ln for ln in t.splitlines() if ln.startswith("| lsq | 512 |")).endswith(" - |")
    assert "ekf <= 700, ekf-q31 <= 1000, ekf+step <= 700, ekf-q31+step <= 1000; over: ekf-q31 K=64 1010." in t
    bad = isr_bench.failures(b)  # 1010 x 2.0 <= 2400: within the model, over the target
    assert len(bad) == 1 and "ekf-q31 K=64: max 1010" in bad[0] and "target 1000" in bad[0]
