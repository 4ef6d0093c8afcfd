"""The stored image of trained ADALINE weights (firmware/include/plumb/weights.h),
read in Python: the simulator's weights file, or a dump of the board's.

The checks are the firmware's (plumb_weights_validate), in the same order,
so a file this module refuses is one the board refuses too, for the same
reason.
"""
from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

MAGIC = 0x54574C50  # "PLWT"
FORMAT = 1
HEADER_BYTES = 112
VARIANTS = {2: "adaline", 5: "adaline-q31"}
Q_FRAC = 8

# plumb_weights_result, as words
E_SIZE, E_MAGIC, E_FORMAT, E_CRC, E_FIELD, E_VALUE = (
    "wrong size (truncated, trailing bytes or no room)", "not a weights image",
    "another image format", "corrupted (CRC mismatch)", "a header field out of range",
    "a weight not finite or beyond the clamp")


class WeightsError(ValueError):
    """A refused image; str() says why, in the firmware's words."""


@dataclass
class Weights:
    variant: str            # adaline | adaline-q31
    window: int             # K
    version: int
    updates: int
    trained: bool
    hold: int
    dt_s: float
    omega_rad_s: float
    xi_per_s: float
    equilibrium: str        # stable | unstable
    t0_s: float
    lsb_rad: float
    sigma0: float
    mu: float
    eps: float
    tol: float
    shift: tuple[int, int, int]
    crc: int
    weights: list            # 3 K floats (adaline) or ints (adaline-q31): l_r | l_u | l_v

    def coefficients(self) -> list[list[float]]:
        """The three rows in rad per rad (q31: w * 2^-shift, per code: times 1)."""
        k = self.window
        rows = [self.weights[m * k:(m + 1) * k] for m in range(3)]
        if self.variant == "adaline-q31":
            rows = [[w * 2.0 ** -self.shift[m] for w in r] for m, r in enumerate(rows)]
        return rows

    def describe(self) -> str:
        return (f"{self.variant}, K = {self.window}, version {self.version}, "
                f"crc 0x{self.crc:08X}, {'trained' if self.trained else 'not trained'} "
                f"({self.updates} updates), w = {self.omega_rad_s / (2 * math.pi):.6g} Hz, "
                f"dt = {self.dt_s:.6g} s, xi = {self.xi_per_s:g} 1/s, {self.equilibrium}, "
                f"tol {self.tol:.3g} rad over {self.hold} samples")


def size(window: int) -> int:
    return HEADER_BYTES + 12 * window + 4


def _clamp_bits(k: int) -> int:
    lg = (k - 1).bit_length() if k > 1 else 0
    return 31 if lg <= 8 else 39 - lg


def parse(img: bytes, max_window: int = 65536) -> Weights:
    """Validate and decode; raises WeightsError with the firmware's reason."""
    n = len(img)
    if n < 8:
        raise WeightsError(E_SIZE)
    magic, fmt, hdr = struct.unpack_from("<IHH", img, 0)
    if magic != MAGIC:
        raise WeightsError(E_MAGIC)
    if fmt != FORMAT or hdr != HEADER_BYTES:
        raise WeightsError(E_FORMAT)
    if n < HEADER_BYTES + 4:
        raise WeightsError(E_SIZE)
    total, = struct.unpack_from("<I", img, 8)
    k, = struct.unpack_from("<I", img, 16)
    if total != n:
        raise WeightsError(E_SIZE)
    crc = zlib.crc32(img[:n - 4]) & 0xFFFFFFFF
    if crc != struct.unpack_from("<I", img, n - 4)[0]:
        raise WeightsError(E_CRC)
    if not 4 <= k <= max_window or size(k) != n:
        raise WeightsError(E_FIELD)
    variant, eq, flags, pad0 = img[12], img[13], img[14], img[15]
    if pad0 or flags & ~1 or any(img[107:112]) or eq > 1:
        raise WeightsError(E_FIELD)
    version, updates, hold = struct.unpack_from("<III", img, 20)
    dt, omega, xi, t0, lsb, sigma0, mu, eps, tol = struct.unpack_from("<9d", img, 32)
    shift = tuple(img[104:107])
    if variant not in VARIANTS or hold == 0 or not math.isfinite(t0):
        raise WeightsError(E_FIELD)
    stable = eq == 0
    for v, ok in ((dt, dt > 0), (omega, omega > 0 and (not stable or omega * dt < math.pi)),
                  (xi, xi >= 0 and (not stable or xi < omega)),
                  (lsb, lsb > 0), (sigma0, sigma0 > 0), (mu, 0 < mu < 2), (eps, eps > 0),
                  (tol, tol > 0)):
        if not (math.isfinite(v) and ok):
            raise WeightsError(E_FIELD)
    if variant == 2 and any(shift) or variant == 5 and any(s < Q_FRAC or s > 62 for s in shift):
        raise WeightsError(E_FIELD)
    if variant == 2:
        w = list(struct.unpack_from(f"<{3 * k}f", img, HEADER_BYTES))
        if not all(math.isfinite(x) for x in w):
            raise WeightsError(E_VALUE)
    else:
        w = list(struct.unpack_from(f"<{3 * k}i", img, HEADER_BYTES))
        b = _clamp_bits(k)
        if not all(-(1 << b) <= x <= (1 << b) - 1 for x in w):
            raise WeightsError(E_VALUE)
    return Weights(VARIANTS[variant], k, version, updates, bool(flags & 1), hold, dt, omega, xi,
                   "unstable" if eq else "stable", t0, lsb, sigma0, mu, eps, tol, shift, crc, w)


def read(path: str) -> Weights:
    with open(path, "rb") as f:
        data = f.read()
    try:
        return parse(data)
    except WeightsError as e:
        raise WeightsError(f"{path}: {e}") from None
