# Issue 11, item 5: plumb-plot on an estimates CSV with a header and no
# rows, on one whose header is wider than its rows, and with -o into a
# folder that does not exist.
# How it showed: tracebacks, exit 1: "IndexError: index 1 is out of bounds
# for axis 1 with size 1" (header only: numpy's empty array), "IndexError:
# index 6 is out of bounds for axis 1 with size 6" (a 7-column header over
# 6-column rows), "FileNotFoundError: ... 'nodir/x.png'" from matplotlib's
# savefig, after the whole input had been read and drawn.
# Fix: the CSV's rows are checked against its header (no rows: "no
# estimates"; another width: both counts named), the output's folder before
# anything is read, and savefig's OSError is caught: one line, exit 1 (a
# file cannot be read or written), as the --help epilog documents.
from __future__ import annotations

import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools", "tests"))
from test_monitor import write_log  # noqa: E402

from plumb_tools import plot  # noqa: E402

HEADER = "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2"
ROW = "0.001,1,1e-3,1e-4,2e-4,9.8e-3\n"


def run(capsys, *argv):
    rc = plot.main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def one_line(err: str) -> bool:
    return "Traceback" not in err and err.count("\n") == 1 and err.startswith("plumb-plot: ")


def test_header_only_csv(tmp_path, capsys):
    csv = tmp_path / "est.csv"
    csv.write_text(HEADER + "\n")
    rc, out, err = run(capsys, csv)
    assert rc == 1 and one_line(err) and "no estimates (a header without rows)" in err
    assert not (tmp_path / "est.png").exists()


@pytest.mark.parametrize("header,row,named,have", [
    (HEADER + ",saturated", ROW, 7, 6),            # the header wider than the rows
    (HEADER, ROW.replace("\n", ",0\n"), 6, 7)])    # the rows wider than the header
def test_header_and_rows_of_another_width(tmp_path, capsys, header, row, named, have):
    csv = tmp_path / "est.csv"
    csv.write_text(header + "\n" + row * 3)
    rc, out, err = run(capsys, csv)
    assert rc == 1 and one_line(err)
    assert f"the header names {named} columns, the rows have {have}" in err


@pytest.mark.parametrize("kind", ["csv", "log"])
def test_output_into_a_missing_folder(tmp_path, capsys, kind):
    src = tmp_path / f"in.{kind}"
    if kind == "csv":
        src.write_text(HEADER + "\n" + ROW * 3)
    else:
        write_log(src)
    out_png = tmp_path / "nodir" / "x.png"
    rc, out, err = run(capsys, src, "-o", out_png)
    assert rc == 1 and one_line(err)
    assert f"cannot write {out_png}: no folder {tmp_path / 'nodir'}" in err


def test_unwritable_output(tmp_path, capsys):
    src = tmp_path / "in.csv"
    src.write_text(HEADER + "\n" + ROW * 3)
    target = tmp_path / "a-folder.png"
    target.mkdir()  # savefig cannot open a folder for writing, whoever runs the test
    rc, out, err = run(capsys, src, "-o", target)
    assert rc == 1 and one_line(err) and f"cannot write {target}" in err


def test_help_documents_exit_codes(capsys):
    with pytest.raises(SystemExit) as e:
        plot.main(["--help"])
    assert e.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "exit status: 0 written" in text and "a header without rows" in text
    assert "the output's folder missing" in text
