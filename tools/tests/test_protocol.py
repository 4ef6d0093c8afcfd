"""The protocol: DBC, generated C codec, docs and shared vectors agree."""
import os
import subprocess

import cantools
import pytest

from plumb_tools import can_vectors, codegen
from plumb_tools.hostsim import ROOT, find_hostsim

VEC = os.path.join(ROOT, "tests", "vectors", "can_frames.txt")
DB = cantools.database.load_file(codegen.DBC)


def test_generated_code_and_docs_are_up_to_date():
    assert codegen.main(["--check"]) == 0


def test_vectors_file_is_up_to_date(tmp_path):
    fresh = tmp_path / "v.txt"
    assert can_vectors.main([str(fresh)]) == 0
    assert fresh.read_text() == open(VEC).read(), "run python -m plumb_tools.can_vectors"


def test_node_ranges_do_not_overlap():
    ids = sorted(m.frame_id for m in DB.messages)
    assert all(b - a >= 16 for a, b in zip(ids, ids[1:]))
    assert ids[-1] + 15 <= 0x7FF
    assert all(not m.is_extended_frame and m.length <= 8 for m in DB.messages)


def parse_vectors():
    out = []
    for line in open(VEC):
        if line.startswith("#") or not line.strip():
            continue
        name, fid, dlc, data, *fields = line.split()
        vals = {}
        for f in fields:
            k, v = f.split("=")
            vals[k] = can_vectors.f32(float(v)) if ("." in v or "e" in v) else int(v)
        out.append((name, int(fid, 16), int(dlc), bytes.fromhex(data), vals))
    return out


def test_cantools_decodes_the_vectors():
    for name, fid, dlc, data, vals in parse_vectors():
        msg = DB.get_message_by_frame_id(fid)
        assert msg.name == name and msg.length == dlc
        dec = msg.decode(data, decode_choices=False, scaling=False)
        for k, v in vals.items():
            assert dec[k] == pytest.approx(v, rel=0, abs=0), (name, k)


def test_cantools_decodes_what_the_c_code_encodes(tmp_path):
    try:
        hostsim = find_hostsim()
    except FileNotFoundError:
        pytest.skip("build tree not found")
    exe = os.path.join(os.path.dirname(hostsim), "tests", "test_proto")
    if not os.path.exists(exe):
        pytest.skip("test_proto not built")
    out = tmp_path / "c.txt"
    subprocess.run([exe, str(out)], check=True, capture_output=True)
    c_frames = [ln.split() for ln in out.read_text().splitlines()]
    vecs = parse_vectors()
    assert len(c_frames) == len(vecs)
    for (cname, chex), (name, fid, _, _, vals) in zip(c_frames, vecs):
        assert cname == name
        dec = DB.get_message_by_frame_id(fid).decode(bytes.fromhex(chex), decode_choices=False,
                                                     scaling=False)
        for k, v in vals.items():
            assert dec[k] == v, (name, k)
