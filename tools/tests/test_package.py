"""Issue 12: the tools work after a plain install of the package, outside the
source tree: the DBC travels inside the package (a file, not the tree's
link), every tool answers --help and --version there (plumb-qemu's --help
included), and $PLUMB_DBC names another DBC."""
from __future__ import annotations

import configparser
import os
import shutil
import subprocess
import sys
import zipfile

import pytest

TOOLS = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    d = tmp_path_factory.mktemp("pkg")
    # a copy of the source (links kept as links: plumb_tools/plumb.dbc -> ../plumb.dbc), so
    # that the build writes nothing into the tree
    src = d / "tools"
    shutil.copytree(TOOLS, src, symlinks=True, ignore=shutil.ignore_patterns(
        "build", "*.egg-info", "tests", ".pytest_cache", "__pycache__"))
    assert os.path.islink(src / "plumb_tools" / "plumb.dbc")
    wheels = d / "wheels"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                        "-q", "-w", str(wheels), str(src)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    (whl,) = list(wheels.glob("plumb_tools-*.whl"))
    with zipfile.ZipFile(whl) as z:
        info = z.getinfo("plumb_tools/plumb.dbc")
        assert info.file_size > 1000 and b"BO_ " in z.read(info)  # the DBC itself, not a link
    site = d / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                        str(site), str(whl)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    (ep,) = list(site.glob("plumb_tools-*.dist-info/entry_points.txt"))
    cfg = configparser.ConfigParser()
    cfg.read(ep)
    work = d / "elsewhere"  # not the source tree: nothing found by a relative path
    work.mkdir()
    return site, dict(cfg["console_scripts"]), work


def run(installed, target, *args, env=None):
    site, _, work = installed
    mod, func = target.split(":")
    code = f"import sys; from {mod} import {func} as m; sys.exit(m())"
    e = dict(os.environ, PYTHONPATH=str(site))
    e.pop("PLUMB_DBC", None)
    e.update(env or {})
    return subprocess.run([sys.executable, "-c", code, *args], cwd=work, env=e,
                          capture_output=True, text=True, timeout=120)


def test_the_installed_package_is_the_one_tested(installed):
    site, _, work = installed
    r = subprocess.run([sys.executable, "-c", "import plumb_tools; print(plumb_tools.__file__)"],
                       cwd=work, env=dict(os.environ, PYTHONPATH=str(site)), capture_output=True,
                       text=True, timeout=60)
    assert r.stdout.startswith(str(site)), r.stdout + r.stderr


def test_every_tool_answers_help_and_version_outside_the_tree(installed):
    site, scripts, _ = installed
    assert {"plumb-cmd", "plumb-log", "plumb-monitor", "plumb-plot", "plumb-replay", "plumb-link",
            "plumb-qemu", "plumb-gen"} <= set(scripts)
    for name, target in sorted(scripts.items()):
        r = run(installed, target, "--help")
        assert r.returncode == 0 and "usage:" in r.stdout, (name, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr, (name, r.stderr)
        r = run(installed, target, "--version")
        assert r.returncode == 0, (name, r.stdout, r.stderr)
        assert r.stdout.startswith(name + " ") and "protocol 1." in r.stdout, (name, r.stdout)
        assert str(site) in r.stdout, (name, r.stdout)  # the packaged DBC


def test_the_dbc_is_found_by_environment(installed, tmp_path):
    _, scripts, _ = installed
    other = tmp_path / "other.dbc"
    other.write_text('VERSION "plumb protocol 9.3"\n')
    r = run(installed, scripts["plumb-cmd"], "--version", env={"PLUMB_DBC": str(other)})
    assert r.returncode == 0 and "protocol 9.3" in r.stdout and str(other) in r.stdout, r.stdout
