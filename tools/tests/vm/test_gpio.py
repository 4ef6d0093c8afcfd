"""GPIO on gpio-sim (tests/vm/run.sh loads it): the ISR-busy line and the
data-ready input. Skipped unless PLUMB_GPIO_SIM=1 and PLUMB_CAN_IFACE are set."""
from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from plumb_tools.hostsim import find_hostsim

IFACE = os.environ.get("PLUMB_CAN_IFACE")
CFG = "/sys/kernel/config/gpio-sim"
pytestmark = pytest.mark.skipif(
    os.environ.get("PLUMB_GPIO_SIM") != "1" or not IFACE or not os.path.isdir(CFG),
    reason="needs gpio-sim loaded and PLUMB_CAN_IFACE (tests/vm/run.sh)")


@pytest.fixture
def sim_chip():
    """A live gpio-sim chip with 4 lines; yields (chip name, sysfs dir)."""
    dev = os.path.join(CFG, "plumbtest")
    os.mkdir(dev)
    bank = os.path.join(dev, "bank0")
    os.mkdir(bank)
    with open(os.path.join(bank, "num_lines"), "w") as f:
        f.write("4")
    with open(os.path.join(dev, "live"), "w") as f:
        f.write("1")
    chip = open(os.path.join(bank, "chip_name")).read().strip()
    devname = open(os.path.join(dev, "dev_name")).read().strip()
    try:
        yield chip, f"/sys/devices/platform/{devname}/{chip}"
    finally:
        with open(os.path.join(dev, "live"), "w") as f:
            f.write("0")
        os.rmdir(bank)
        os.rmdir(dev)


def pull(sysdir, line, up):
    with open(f"{sysdir}/sim_gpio{line}/pull", "w") as f:
        f.write("pull-up" if up else "pull-down")


def value(sysdir, line):
    return int(open(f"{sysdir}/sim_gpio{line}/value").read())


def test_data_ready_edges_run_the_isr_once_each_and_busy_pulses(sim_chip):
    import can
    chip, sysdir = sim_chip
    hostsim = find_hostsim()
    pull(sysdir, 1, False)
    p = subprocess.Popen([hostsim, "run", "--can", IFACE, "--estimator", "lsq", "--omega-hz", "2",
                          "--sigma", "1e-5", "--gpio-chip", chip, "--gpio-isr-line", "0",
                          "--gpio-drdy-line", "1", "--gpio-led-line", "2"],
                         stderr=subprocess.PIPE, text=True)
    bus = can.Bus(interface="socketcan", channel=IFACE,
                  can_filters=[{"can_id": 0x220, "can_mask": 0x7FF}])
    n = 40
    try:
        time.sleep(0.5)
        assert p.poll() is None, p.stderr.read()
        info = subprocess.run(["gpioinfo", chip], capture_output=True, text=True).stdout
        assert "plumb-hostsim" in info  # the lines are held by the simulator
        for k in range(n):
            data = k.to_bytes(2, "little") + (1000 + k).to_bytes(3, "little", signed=True)
            bus.send(can.Message(arbitration_id=0x040, data=data, is_extended_id=False))
            time.sleep(0.005)          # the sample is in the mailbox
            pull(sysdir, 1, True)      # rising edge: one ISR
            end = time.monotonic() + 5
            seen = None
            while time.monotonic() < end and seen != k:
                m = bus.recv(timeout=0.2)
                if m is not None:
                    seen = int.from_bytes(m.data[0:2], "little")
            assert seen == k, f"no ISR for edge {k}"
            assert value(sysdir, 0) == 0  # busy line low again between ISRs
            pull(sysdir, 1, False)
            time.sleep(0.01)           # gpio-sim loses edges toggled back to back
        m = bus.recv(timeout=0.3)
        assert m is None, "an ISR ran without an edge"
    finally:
        bus.shutdown()
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=20)
    assert p.returncode == 0, err
    assert f"data ready: {n} edges ran the ISR" in err, err
    assert f"ISR busy line      {n} rising, {n} falling edges (read-back mismatches 0)" in err, err
    assert f"samples processed  {n}" in err


def test_gpio_errors_are_clear(sim_chip):
    chip, _ = sim_chip
    hostsim = find_hostsim()
    base = [hostsim, "run", "--can", IFACE, "--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5"]
    r = subprocess.run(base + ["--gpio-chip", "nosuchchip", "--gpio-isr-line", "0"],
                       capture_output=True, text=True, timeout=20)
    assert r.returncode == 1 and "GPIO chip 'nosuchchip' not found" in r.stderr
    r = subprocess.run(base + ["--gpio-chip", chip, "--gpio-isr-line", "17"],
                       capture_output=True, text=True, timeout=20)
    assert r.returncode == 1 and "GPIO line '17'" in r.stderr
    r = subprocess.run(base + ["--gpio-isr-line", "0"], capture_output=True, text=True, timeout=20)
    assert r.returncode == 2 and "need --gpio-chip" in r.stderr
