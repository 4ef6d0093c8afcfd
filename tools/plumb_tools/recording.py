"""Recording and estimate CSV files (docs/formats.md)."""
from __future__ import annotations

import os
import tempfile
import warnings
from dataclasses import dataclass

import numpy as np

REC_COLUMNS = ("t_s", "angle_rad", "true_alpha_r", "true_alpha_c", "true_alpha_s")
EST_COLUMNS = ("t_s", "valid", "alpha_r", "alpha_c", "alpha_s", "accel_mps2")


@dataclass
class Recording:
    t: np.ndarray
    angle: np.ndarray
    truth: np.ndarray | None  # (n, 3): alpha_r, alpha_c, alpha_s

    @property
    def dt(self) -> float:
        return float((self.t[-1] - self.t[0]) / (len(self.t) - 1))


def write_recording(path: str, rec: Recording) -> None:
    """Write atomically (temporary file, then rename)."""
    cols = [rec.t, rec.angle]
    header = ["t_s", "angle_rad"]
    if rec.truth is not None:
        cols += [rec.truth[:, 0], rec.truth[:, 1], rec.truth[:, 2]]
        header += ["true_alpha_r", "true_alpha_c", "true_alpha_s"]
    data = np.column_stack(cols)
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".plumb-", suffix=".csv", dir=d)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(",".join(header) + "\n")
            # %.17g round-trips doubles: t_s spacing stays exact.
            np.savetxt(f, data, fmt="%.17g", delimiter=",")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _read_table(path: str) -> tuple[list[str], np.ndarray]:
    """The header and the rows, every row as wide as the header (ValueError
    naming the file otherwise, also for a file without rows)."""
    with open(path) as f:
        header = [h.strip() for h in f.readline().strip().split(",")]
    with warnings.catch_warnings():  # an empty table is refused below, not warned about
        warnings.simplefilter("ignore", UserWarning)
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[0] == 0:
        raise ValueError(f"{path}: no rows after the header")
    if data.shape[1] != len(header):
        raise ValueError(f"{path}: rows of {data.shape[1]} values under a header of "
                         f"{len(header)} columns")
    return header, data


def read_recording(path: str) -> Recording:
    header, data = _read_table(path)
    idx = {h: i for i, h in enumerate(header)}
    for c in ("t_s", "angle_rad"):
        if c not in idx:
            raise ValueError(f"{path}: header lacks the required column {c}")
    truth = None
    if all(c in idx for c in REC_COLUMNS[2:]):
        truth = data[:, [idx[c] for c in REC_COLUMNS[2:]]]
    return Recording(data[:, idx["t_s"]], data[:, idx["angle_rad"]], truth)


EST_FIXED_COLUMNS = EST_COLUMNS + ("alpha_r_lsb", "alpha_c_lsb", "alpha_s_lsb", "saturated")
# The status bits (PLUMB_EST_*, firmware/include/plumb/types.h), the last
# column since plumb-hostsim 1.6; files without it are still read.
EST_FLAGS = {"valid": 1, "training": 2, "trained": 4, "no_target": 8, "saturated": 16,
             "diverged": 32, "out_of_range": 64, "step": 128, "rejected": 256, "sensor_fault": 512}
EST_LAYOUTS = (EST_COLUMNS, EST_FIXED_COLUMNS, EST_COLUMNS + ("flags",),
               EST_FIXED_COLUMNS + ("flags",))


def read_estimates(path: str) -> dict[str, np.ndarray]:
    """An estimates CSV (float32 estimators, or fixed point with the exact
    *_lsb columns; with or without the last `flags` column) as
    {column: array}."""
    header, data = _read_table(path)
    if tuple(header) not in EST_LAYOUTS:
        raise ValueError(f"{path}: unexpected header {header}")
    return {h: data[:, i] for i, h in enumerate(header)}
