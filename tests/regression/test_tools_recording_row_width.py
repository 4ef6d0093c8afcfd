"""Issue 11 (found by tests/fuzz/test_fuzz_readers.py, the Python readers'
fuzzing): read_recording raised IndexError (not the documented ValueError)
when the rows had fewer values than the header has columns, or when there
were no rows at all (`t_s,angle_rad\\n`), so plumb-replay, plumb-demo and
plumb-plot --truth ended in a traceback. Fix: the table reader refuses a
file without rows or with rows of another width than the header, naming
the file (tools/plumb_tools/recording.py)."""
import pytest

from plumb_tools.recording import read_estimates, read_recording


@pytest.mark.parametrize("text", ["t_s,angle_rad\n", "t_s,angle_rad\n0\n0.001\n",
                                  "t_s,angle_rad,true_alpha_r,true_alpha_c,true_alpha_s\n0,1\n1,2\n"])
def test_recording_rows_narrower_than_header_refused(tmp_path, text):
    p = tmp_path / "rec.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match="rec.csv"):
        read_recording(str(p))


def test_estimates_rows_narrower_than_header_refused(tmp_path):
    p = tmp_path / "est.csv"
    p.write_text("t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2\n0,1,2\n")
    with pytest.raises(ValueError, match="est.csv"):
        read_estimates(str(p))


def test_good_recording_still_read(tmp_path):
    p = tmp_path / "rec.csv"
    p.write_text("t_s,angle_rad\n0,0.001\n0.001,0.002\n")
    r = read_recording(str(p))
    assert list(r.angle) == [0.001, 0.002]
