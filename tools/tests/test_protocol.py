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


def _choices(msg, sig):
    return {int(k): str(v) for k, v in DB.get_message_by_name(msg).get_signal_by_name(sig).choices.items()}


def test_estimators_and_parameters_match_the_firmware():
    """The DBC's estimator and parameter tables are the firmware's: the
    estimator table's names in app.c (ids by position), params.c's names,
    and the version in proto.h."""
    import re
    app = open(os.path.join(ROOT, "firmware", "src", "app.c")).read()
    est = {}
    for ident, name in re.findall(r"\[PLUMB_ESTIMATOR_(\w+)\] = \{\.name = \"([^\"]+)\"", app):
        est[name] = ident
    hdr = open(os.path.join(ROOT, "firmware", "include", "plumb", "app.h")).read()
    ids = {k: int(v) for k, v in re.findall(r"PLUMB_ESTIMATOR_(\w+) = (\d+)", hdr)}
    firmware = {ids[ident]: name for name, ident in est.items()}
    assert firmware[6] == "ekf" and firmware[7] == "ekf-q31"
    for msg in ("ESTIMATE_INFO", "STATUS"):
        assert _choices(msg, "estimator") == firmware, msg
        sig = DB.get_message_by_name(msg).get_signal_by_name("estimator")
        assert sig.maximum == max(firmware) and 2 ** sig.length > max(firmware)
    from plumb_tools import paramspec
    names = [p.name for p in paramspec.params(DB)]
    assert names[14:] == ["q_w", "step_threshold", "train_tol", "train_hold", "retune", "step_restart",
                          "node"]
    for msg in ("COMMAND", "RESPONSE"):
        assert _choices(msg, "index") == dict(enumerate(names)), msg
    # the version: the DBC's, generated into plumb_ids.h (proto.h includes it)
    ids = open(codegen.IDS_OUT).read()
    major = int(re.search(r"PLUMB_PROTO_MAJOR (\d+)u", ids).group(1))
    minor = int(re.search(r"PLUMB_PROTO_MINOR (\d+)u", ids).group(1))
    assert DB.version == f"plumb protocol {major}.{minor}"
    assert f"# CAN protocol (version {major}.{minor})" in open(os.path.join(ROOT, "docs", "protocol.md")).read()
    assert '#include "plumb/gen/plumb_ids.h"' in open(os.path.join(ROOT, "firmware", "include", "plumb", "proto.h")).read()


def _hand_written(path):
    """A firmware source without its comments."""
    import re
    text = open(os.path.join(ROOT, path)).read()
    return re.sub(r"/\*.*?\*/|//[^\n]*", "", text, flags=re.S)


def test_protocol_constants_are_written_once():
    """The frame ids, opcodes, results, parameter indices and the version are
    the DBC's, generated (plumb_ids.h): no hand-written copy in the headers
    that name them, and params.c has no parameter names or ranges of its own
    (the generated table)."""
    import re
    for path in ("firmware/include/plumb/proto.h", "firmware/include/plumb/node.h",
                 "firmware/include/plumb/params.h", "firmware/src/params.c",
                 "firmware/src/node.c", "firmware/src/proto.c"):
        code = _hand_written(path)
        for pat in (r"PLUMB_(ID|OP|RESULT|REASON|P)_\w+\s*=", r"#define PLUMB_PROTO_M(AJ|IN)OR"):
            assert not re.search(pat, code), (path, pat)
    params_c = _hand_written("firmware/src/params.c")
    assert '"omega_hz"' not in params_c and '#include "gen/plumb_params_table.h"' in params_c
    assert '#include "gen/plumb_dbc_check.h"' in open(os.path.join(ROOT, "firmware", "src", "node.c")).read()


def test_every_parameter_is_described():
    """Each parameter has its unit, range or enum in the DBC; the ranges parse
    and mean what the firmware checked before they moved there."""
    from plumb_tools import paramspec
    ps = paramspec.by_name(DB)
    assert len(ps) == len(_choices("COMMAND", "index"))
    assert ps["omega_hz"].unit == "Hz" and ps["sigma"].unit == "rad"
    assert ps["equilibrium"].enum == {0: "stable", 1: "unstable"}
    assert ps["kf_form"].enum == {1: "quadrature", 2: "ode"}
    assert ps["retune"].enum == ps["step_restart"].enum == {0: "off", 1: "on"}
    assert ps["estimator"].enum == _choices("ESTIMATE_INFO", "estimator")
    m = {"PLUMB_MAX_WINDOW": 4096}
    cases = {"window": ([0, 4, 4096], [1, 3, 4.5, 4097, -1]), "mu": ([0.02, 1.99], [0, 2, -1]),
             "q_r": ([-1, 0, 1e-9], [-0.5, -2]), "train_tol": ([-1, 1e-6], [0, -2]),
             "train_hold": ([0, 1, 4294967295], [-1, 0.5, 4294967296]),
             "telemetry_divider": ([1, 65535], [0, 65536]), "scale": ([-3e38, 0, 3e38], []),
             "estimator": ([0, 7], [8, -1, 0.5]), "kf_form": ([1, 2], [0, 3])}
    for name, (good, bad) in cases.items():
        for v in good:
            assert ps[name].contains(v, m) is True, (name, v)
        for v in bad + [float("nan"), float("inf")]:
            assert ps[name].contains(v, m) is False, (name, v)
    redesign = {n for n, p in ps.items() if p.redesigns}
    assert redesign == {"omega_hz", "sigma", "window", "xi", "equilibrium", "kf_form", "q_r",
                        "q_v", "mu", "lsb_rad", "q_w", "step_threshold"}


def test_refusal_reasons_are_the_firmware_status_codes():
    """RESPONSE reason 1..63 are types.h's plumb_status codes negated, by
    name, and reason_text their plumb_status_str words (types.c): a status
    added or renumbered without the DBC fails here (the numbers also at
    compile time, plumb_dbc_check.h)."""
    import re
    from plumb_tools import paramspec
    types_h = open(os.path.join(ROOT, "firmware", "include", "plumb", "types.h")).read()
    status = {-int(v): k for k, v in re.findall(r"PLUMB_ERR_(\w+) = (-\d+)", types_h)}
    types_c = open(os.path.join(ROOT, "firmware", "src", "types.c")).read()
    words = dict(re.findall(r"case PLUMB_ERR_(\w+): return \"([^\"]*)\";", types_c))
    reasons = paramspec.reasons(DB)
    assert {k: v[0] for k, v in reasons.items() if 1 <= k <= 63} == status
    for k, name in status.items():
        assert reasons[k][1] == words[name], name
    assert all(text for _, text in reasons.values())
    resp = DB.get_message_by_name("RESPONSE")
    assert resp.get_signal_by_name("index").multiplexer_ids == [0]
    assert resp.get_signal_by_name("reason").multiplexer_ids == list(range(1, 256))


def test_status_pages_are_described():
    """Every STATUS page has a name and its signals a comment (pages 12, 13:
    the ekf); the node's page count (node.h) is the DBC's."""
    import re
    st = DB.get_message_by_name("STATUS")
    pages = _choices("STATUS", "page")
    node_h = open(os.path.join(ROOT, "firmware", "include", "plumb", "node.h")).read()
    n = int(re.search(r"PLUMB_NODE_STATUS_PAGES (\d+)u", node_h).group(1))
    assert sorted(pages) == list(range(n)) and st.get_signal_by_name("page").maximum == n - 1
    assert pages[12] == "ekf_nis" and pages[13] == "ekf_w"
    by_page = {}
    for s in st.signals:
        for p in s.multiplexer_ids or []:
            by_page.setdefault(p, []).append(s)
    assert sorted(by_page) == list(range(n))
    for p in range(1, n):
        for s in by_page[p]:
            assert s.comment, (p, s.name)
    ekf = {s.name: s for p in (12, 13) for s in by_page[p]}
    assert ekf["ekf_nis"].is_float and ekf["ekf_w_hz"].is_float and ekf["ekf_w_hz"].unit == "Hz"
    assert ekf["ekf_steps"].length == 24 and ekf["ekf_divergences"].length == 24
    assert st.get_signal_by_name("diverged").comment


def test_ekf_state_bits_and_range_page():
    """Protocol 1.6: ESTIMATE_INFO's one-bit out_of_range, step, diverged at
    bits 26, 27, 28 (PLUMB_EST_RANGE, _STEP, _DIVERGED; proto.c packs
    them), STATUS page 23 (range_exits, ekf_parked), the reason 28 RETUNE,
    each described; the page cycle and health.py's page count follow."""
    from plumb_tools import health, paramspec
    assert DB.version == "plumb protocol 1.6"
    info = DB.get_message_by_name("ESTIMATE_INFO")
    for name, bit in (("out_of_range", 26), ("step", 27), ("diverged", 28)):
        s = info.get_signal_by_name(name)
        assert (s.start, s.length, s.is_signed) == (bit, 1, False), name
        assert s.comment and s.comment.startswith("Protocol 1.6 on."), name
    # the frame's bits: only that one set
    base = {s.name: 0 for s in info.signals}
    for name, bit in (("out_of_range", 26), ("step", 27), ("diverged", 28)):
        data = info.encode({**base, name: 1})
        assert int.from_bytes(data, "little") == 1 << bit, name
    proto_c = open(os.path.join(ROOT, "firmware", "src", "proto.c")).read()
    for field, flag in (("out_of_range", "RANGE"), ("step", "STEP"), ("diverged", "DIVERGED")):
        assert f".{field} = (fl & PLUMB_EST_{flag}) ? 1u : 0u" in proto_c, field
    st = DB.get_message_by_name("STATUS")
    assert _choices("STATUS", "page")[23] == "ekf_range"
    exits, parked = st.get_signal_by_name("range_exits"), st.get_signal_by_name("ekf_parked")
    assert exits.multiplexer_ids == [23] and parked.multiplexer_ids == [23]
    assert (exits.length, parked.length) == (32, 1) and exits.comment and parked.comment
    assert "page 0 to 23" in DB.get_message_by_name("STATUS").comment
    assert health.STATUS_PAGES == len(_choices("STATUS", "page")) == 24
    assert paramspec.reasons(DB)[28] == ("RETUNE", "retune needs the stable equilibrium")
    ps = paramspec.by_name(DB)
    assert "RETUNE" in ps["retune"].valid and "RETUNE" in ps["equilibrium"].valid
