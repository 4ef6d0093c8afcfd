"""The weights image read in Python (plumb_tools.weights) against the vector
the C encoder makes (tests/vectors/weights_f32_k8.bin, checked byte for byte
by tests/unit/test_weights.c), and the same refusals as the firmware."""
from __future__ import annotations

import os
import struct
import zlib

import pytest

from plumb_tools import weights
from plumb_tools.hostsim import ROOT

VECTOR = os.path.join(ROOT, "tests", "vectors", "weights_f32_k8.bin")


def vector() -> bytes:
    with open(VECTOR, "rb") as f:
        return f.read()


def reseal(b: bytearray) -> bytes:
    b[-4:] = struct.pack("<I", zlib.crc32(bytes(b[:-4])) & 0xFFFFFFFF)
    return bytes(b)


def test_reads_the_c_vector():
    w = weights.parse(vector())
    assert (w.variant, w.window, w.version, w.updates, w.trained, w.hold) == \
        ("adaline", 8, 3, 4321, True, 500)
    assert w.crc == 0x7E153696 == zlib.crc32(vector()[:-4])
    assert w.dt_s == 1e-3 and w.equilibrium == "stable" and w.lsb_rad == 1e-8
    assert abs(w.omega_rad_s - 2 * 3.141592653589793 * 10) < 1e-12
    assert w.weights == [(i - 12) * 0.125 for i in range(24)]
    assert len(w.coefficients()) == 3 and w.coefficients()[2][-1] == 1.375
    assert "K = 8, version 3, crc 0x7E153696" in w.describe()


def test_refusals_match_the_firmware():
    v = vector()
    for n in range(len(v)):
        with pytest.raises(weights.WeightsError, match="wrong size"):
            weights.parse(v[:n])
    with pytest.raises(weights.WeightsError, match="wrong size"):
        weights.parse(v + b"\0")
    for byte in range(len(v)):
        b = bytearray(v)
        b[byte] ^= 0x10
        with pytest.raises(weights.WeightsError):
            weights.parse(bytes(b))
    b = bytearray(v)
    b[200] ^= 1
    with pytest.raises(weights.WeightsError, match="CRC"):
        weights.parse(bytes(b))
    b = bytearray(v)
    b[12] = 3  # variant kf-q31, resealed
    with pytest.raises(weights.WeightsError, match="header field"):
        weights.parse(reseal(b))
    b = bytearray(v)
    b[112:116] = struct.pack("<f", float("nan"))
    with pytest.raises(weights.WeightsError, match="not finite"):
        weights.parse(reseal(b))


def test_read_names_the_file(tmp_path):
    p = tmp_path / "w.bin"
    p.write_bytes(vector()[:-1])
    with pytest.raises(weights.WeightsError, match=r"w\.bin: wrong size"):
        weights.read(str(p))
