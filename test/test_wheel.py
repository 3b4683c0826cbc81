"""The package installed from a wheel, run from outside the source tree.

The unit tests check the order in which ``ros_env.find_share_file`` looks for the package's data
files (config, launch file, models): the source tree, the ``AMENT_PREFIX_PATH`` prefixes, then the
install prefixes of the running Python, where pip puts a wheel's ``data_files``. The last test
builds a wheel of a copy of the repository, installs it into a new venv that reuses the pinned
packages of the test's own venv, and runs ``hrp2-suspension run obstacle --graph`` with it.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pytest

from hrp2_suspension import graph, ros_env
from hrp2_suspension.lifecycle import node_pids
from hrp2_suspension.params.loading import config_file

REPO = Path(__file__).resolve().parent.parent
SHARE = Path("share") / ros_env.PACKAGE_NAME
# a private domain: 30-37 is used by no other test (they take 42, 50-229 and conftest's 100-199)
DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", "0")) % 8 + 30
RUN_DURATION_S = 4.5  # simulated: the 3 s stand, then the first step (steps >= 1)
# generated or private folders of a working tree, not part of what a wheel is built from
NOT_SOURCE = (".git", ".venv", "build", "install", "log", "out", "dist", "*.egg-info",
              "__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis")


def _fake_prefix(root: Path, name: str = "mujoco_bridge.yaml") -> Path:
    """A prefix holding ``share/hrp2_suspension/config/<name>``; returns the file."""
    path = root / SHARE / "config" / name
    path.parent.mkdir(parents=True)
    path.write_text("mujoco_bridge:\n  ros__parameters: {}\n")
    return path


@pytest.fixture
def no_source_tree(tmp_path, monkeypatch) -> Path:
    """find_share_file as seen from an installed copy: the source tree holds nothing, and
    neither do sysconfig's data path nor the user's (whatever the test's venv holds)."""
    empty = tmp_path / "source"
    empty.mkdir()
    monkeypatch.setattr(ros_env, "SOURCE_ROOT", empty)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.setattr(sysconfig, "get_path", lambda *_: str(tmp_path / "data"))
    monkeypatch.setattr(ros_env.site, "ENABLE_USER_SITE", False)
    return empty


def test_share_dirs_order(tmp_path, monkeypatch) -> None:
    """The source tree, then each AMENT_PREFIX_PATH prefix in its order, then sys.prefix."""
    monkeypatch.setattr(ros_env, "SOURCE_ROOT", tmp_path / "source")
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "venv"))
    env = {"AMENT_PREFIX_PATH": os.pathsep.join([str(tmp_path / "a"), "", str(tmp_path / "b")])}
    dirs = ros_env.share_dirs(env)
    assert dirs[:3] == [tmp_path / "source", tmp_path / "a" / SHARE, tmp_path / "b" / SHARE]
    assert tmp_path / "venv" / SHARE in dirs[3:]
    assert Path(sysconfig.get_path("data")) / SHARE in dirs[3:]
    assert len(dirs) == len(set(dirs))


def test_share_file_found_under_the_python_prefix(tmp_path, monkeypatch, no_source_tree) -> None:
    """A wheel's data_files under sys.prefix, no AMENT_PREFIX_PATH: config, graph.config_dir
    and params.config_file all find them."""
    expected = _fake_prefix(tmp_path / "venv")
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "venv"))
    assert ros_env.find_share_file("config/mujoco_bridge.yaml") == expected
    assert graph.config_dir() == expected.parent
    assert config_file("mujoco_bridge") == expected
    assert ros_env.find_share_file("config/stabilizer.yaml") is None


def test_share_file_precedence(tmp_path, monkeypatch, no_source_tree) -> None:
    """The source tree before an ament prefix, an ament prefix before sys.prefix."""
    in_venv = _fake_prefix(tmp_path / "venv")
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "venv"))
    in_ament = _fake_prefix(tmp_path / "ament")
    env = {"AMENT_PREFIX_PATH": str(tmp_path / "ament")}
    assert ros_env.find_share_file("config/mujoco_bridge.yaml", env) == in_ament
    assert ros_env.find_share_file("config/mujoco_bridge.yaml", {}) == in_venv
    in_source = no_source_tree / "config" / "mujoco_bridge.yaml"
    in_source.parent.mkdir()
    in_source.write_text("")
    assert ros_env.find_share_file("config/mujoco_bridge.yaml", env) == in_source


def test_share_file_not_found(tmp_path, monkeypatch, no_source_tree) -> None:
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "venv"))
    assert ros_env.find_share_file("config/mujoco_bridge.yaml", {}) is None
    with pytest.raises(graph.GraphError, match="cannot find config"):
        graph.config_dir()


REUSE_MODULE = '''"""This venv's packages, then those of {site} (as site would add them), less that
venv's editable install of hrp2_suspension (the source tree)."""
import os
import sys

SITE = {site!r}


def _add() -> None:
    sys.path.append(SITE)
    for name in sorted(os.listdir(SITE)):
        if not name.endswith(".pth") or name.startswith("__editable__"):
            continue
        with open(os.path.join(SITE, name), encoding="utf-8") as lines:
            for line in lines:
                line = line.rstrip()
                if not line or line.startswith("#"):
                    continue
                if line.startswith(("import ", "import\\t")):
                    exec(line)
                    continue
                path = os.path.join(SITE, line)
                if os.path.exists(path) and path not in sys.path:
                    sys.path.append(path)


_add()
'''

CHECK = """
import json, sys
import hrp2_suspension
from hrp2_suspension import graph, ros_env
print(json.dumps({
    "module": hrp2_suspension.__file__, "prefix": sys.prefix, "path": sys.path,
    "finders": [repr(f) for f in sys.meta_path],
    "config": str(graph.config_dir()),
    "profile": str(ros_env.find_share_file(ros_env.LOOPBACK_PROFILE)),
    "launch": str(ros_env.find_share_file("launch/hrp2_suspension.launch.py")),
    "model": str(ros_env.find_share_file("models/hrp2c.xml")),
}))
"""


def _mirror(src: Path, dst: Path) -> None:
    """``dst`` gets ``src``'s folders and a symlink to each of its files, less any named
    hrp2_suspension (what pip then installs into ``dst`` stays in ``dst``)."""
    for folder, dirs, files in os.walk(src):
        target = dst / Path(folder).relative_to(src)
        target.mkdir(exist_ok=True)
        dirs[:] = [d for d in dirs if d != ros_env.PACKAGE_NAME]
        for name in files:
            if name != ros_env.PACKAGE_NAME:
                (target / name).symlink_to(Path(folder) / name)


def _can_build_a_wheel() -> bool:
    """``setup.py bdist_wheel``: setuptools >= 70.1 has it, older ones need ``wheel``."""
    return any(importlib.util.find_spec(name) is not None
               for name in ("wheel", "setuptools.command.bdist_wheel"))


def _run(cmd: list[str], log: Path, timeout: float, **kwargs) -> int:
    """``cmd`` in a session of its own, output to ``log``; on a timeout the whole session is
    killed (no process outlives the test)."""
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True, **kwargs)
        try:
            return proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{cmd[:3]} still running after {timeout} s:\n{log.read_text()}")
        finally:
            with contextlib.suppress(ProcessLookupError):  # the session's leftovers, if any
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_wheel_installs_and_runs_the_graph(tmp_path) -> None:
    """pip wheel of the repository, installed in a new venv, run from another folder:
    ``hrp2-suspension run obstacle --graph`` finds the config in the venv's
    share/hrp2_suspension (no AMENT_PREFIX_PATH, no source tree) and writes its result."""
    assert _can_build_a_wheel(), (
        "pip wheel --no-build-isolation needs setup.py bdist_wheel: setuptools < 70.1 "
        "has it only with the 'wheel' package (requirements.txt)")
    started = time.monotonic()
    # 1. a wheel of a copy of the tree (an in-tree build writes build/ and *.egg-info)
    source = tmp_path / "source"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(*NOT_SOURCE), symlinks=True)
    dist = tmp_path / "dist"
    base_env = {**os.environ, "PIP_NO_CACHE_DIR": "1", "TMPDIR": str(tmp_path)}
    log = tmp_path / "wheel.log"
    rc = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
               "--no-index", "-w", str(dist), str(source)], log, 120, cwd=tmp_path, env=base_env)
    assert rc == 0, log.read_text()
    (wheel,) = dist.glob("hrp2_suspension-*.whl")

    # 2. a venv that reuses this one's packages, and the wheel installed in it
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=60)
    python = venv / "bin" / "python"
    site = Path(subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
        check=True, capture_output=True, text=True, timeout=30).stdout.strip())
    (site / "_reuse_test_venv.py").write_text(
        REUSE_MODULE.format(site=sysconfig.get_path("purelib")))
    (site / "_reuse_test_venv.pth").write_text("import _reuse_test_venv\n")
    # the ROS packages' share folders (their .msg files, wire.schema reads them under
    # sys.prefix), as a new user's venv has them from requirements.txt
    _mirror(Path(sys.prefix) / "share", venv / "share")
    # the new user's shell: no PYTHONPATH, no ROS workspace sourced, the venv's bin first.
    # The ROS libraries are those this venv's ros_wheels_bootstrapper found (LD_LIBRARY_PATH).
    env = {k: v for k, v in base_env.items()
           if not k.startswith(("PYTHON", "AMENT_", "COLCON_", "CMAKE_PREFIX_PATH"))}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    log = tmp_path / "install.log"
    # --ignore-installed: this venv's editable hrp2_suspension is visible and stays as it is
    rc = _run([str(python), "-m", "pip", "install", "--no-deps", "--no-index",
               "--ignore-installed", str(wheel)], log, 120, cwd=tmp_path, env=env)
    assert rc == 0, log.read_text()
    share = venv / SHARE
    assert (share / "config" / "mujoco_bridge.yaml").is_file()

    # 3. from another folder: the package and its share files come from the new venv
    run = tmp_path / "run"
    run.mkdir()
    check = subprocess.run([str(python), "-c", CHECK], cwd=run, env=env, capture_output=True,
                           text=True, timeout=60)
    assert check.returncode == 0, check.stderr
    found = json.loads(check.stdout.splitlines()[-1])
    assert Path(found["prefix"]) == venv
    assert Path(found["module"]).is_relative_to(venv), found["module"]
    assert not any((run / p).resolve() in (REPO, REPO / "hrp2_suspension")
                   for p in found["path"]), found["path"]
    assert not any("editable" in f.lower() for f in found["finders"]), found["finders"]
    assert Path(found["config"]) == share / "config"
    assert Path(found["profile"]) == share / "config" / "fastdds_loopback.xml"
    assert Path(found["launch"]) == share / "launch" / "hrp2_suspension.launch.py"
    assert Path(found["model"]) == share / "models" / "hrp2c.xml"

    # 4. the node graph (its five nodes in one process), on loopback, on a private domain
    env.update(FASTRTPS_DEFAULT_PROFILES_FILE=found["profile"], ROS_DOMAIN_ID=str(DOMAIN_ID),
               ROS_LOG_DIR=str(tmp_path / "ros_log"), RMW_IMPLEMENTATION=ros_env.DEFAULT_RMW)
    result = tmp_path / "result.json"
    log = tmp_path / "run.log"
    rc = _run([str(venv / "bin" / "hrp2-suspension"), "run", "obstacle", "--graph",
               "--duration", str(RUN_DURATION_S), "--json", str(result)], log, 120,
              cwd=run, env=env)
    assert rc == 0, log.read_text()
    assert node_pids(DOMAIN_ID) == []
    record = json.loads(result.read_text())
    assert record["scenario"] == "obstacle" and record["mode"] == "lockstep"
    assert record["sim_time_s"] == pytest.approx(RUN_DURATION_S, abs=0.01)
    assert record["fell"] is False and record["steps"] >= 1, record
    assert list(run.iterdir()) == []  # nothing written where it ran
    print(f"wheel built, installed and run in {time.monotonic() - started:.1f} s")
