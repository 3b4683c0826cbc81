"""The ament_python package builds with colcon and installs what ``ros2 run``/``ros2 launch`` use.

The build runs on a copy of the source tree (no .venv, .git, out) in tmp_path, with the venv's
colcon and python3 (colcon-common-extensions is pinned in requirements.txt).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hrp2_suspension.ros_env import default_ros_env

REPO = Path(__file__).resolve().parent.parent
VENV_BIN = Path(sys.prefix) / "bin"
PACKAGE = "hrp2_suspension"
NODES = ("mujoco_bridge", "pattern_generator", "motion_suspension", "stabilizer", "joint_servo")
EXECUTABLES = (*NODES, "hrp2-suspension")
DOMAIN_ID = 161  # the installed-node check below

_IGNORE = shutil.ignore_patterns(
    ".venv", ".git", "out", "build", "install", "log", "*.egg-info", "__pycache__",
    ".pytest_cache", ".ruff_cache", ".hypothesis", "MUJOCO_LOG.TXT",
)


def _clean_env() -> dict[str, str]:
    """This environment without any ROS/colcon workspace of the caller (no underlay chaining),
    with the venv first on PATH so colcon's python3 is the venv's."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("COLCON_", "AMENT_", "CMAKE_PREFIX_PATH"))}
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    env.pop("PYTHONPATH", None)
    return env


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    """colcon build of a copy of the package; returns install/hrp2_suspension."""
    colcon = VENV_BIN / "colcon"
    if not colcon.is_file():
        pytest.fail(f"{colcon} is missing: colcon-common-extensions from requirements.txt is not "
                    "installed in the venv (make install)")
    work = tmp_path_factory.mktemp("colcon")
    src = work / "src" / PACKAGE
    shutil.copytree(REPO, src, ignore=_IGNORE)
    env = _clean_env()
    env["COLCON_HOME"] = str(work / "colcon_home")  # no user defaults / mixins
    cmd = [str(colcon), "--log-base", str(work / "log"), "build",
           "--base-paths", str(work / "src"),
           "--build-base", str(work / "build"), "--install-base", str(work / "install")]
    proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=50)
    assert proc.returncode == 0, f"colcon build failed:\n{proc.stdout}\n{proc.stderr}"
    assert "1 package finished" in proc.stdout, proc.stdout
    return work / "install" / PACKAGE


@pytest.mark.parametrize("name", EXECUTABLES)
def test_executables_installed(install, name) -> None:
    exe = install / "lib" / PACKAGE / name
    assert exe.is_file(), f"{exe} missing; lib/{PACKAGE}: {sorted(os.listdir(exe.parent))}"
    assert os.access(exe, os.X_OK), f"{exe} is not executable"
    shebang = exe.read_text().splitlines()[0]
    # colcon ran setup.py with the venv's python3: the scripts must run with it (its rclpy etc.)
    assert shebang.startswith(f"#!{VENV_BIN}/python"), shebang


def test_share_files_installed(install) -> None:
    share = install / "share" / PACKAGE
    configs = {p.name for p in (share / "config").glob("*.yaml")}
    assert configs == {f"{n}.yaml" for n in NODES} | {"realtime.yaml"}
    assert (share / "config" / "fastdds_loopback.xml").is_file()
    assert (share / "config" / "sros2" / "hrp2_suspension.policy.xml").is_file()
    assert (share / "models" / "hrp2c.xml").is_file()
    assert (share / "launch" / "hrp2_suspension.launch.py").is_file()
    assert (share / "package.xml").is_file()
    marker = install / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file()
    # the YAMLs are the ones of the source tree
    for n in NODES:
        assert (share / "config" / f"{n}.yaml").read_text() == \
            (REPO / "config" / f"{n}.yaml").read_text()


def _installed_env(install: Path) -> dict[str, str]:
    """What sourcing install/setup.bash sets for this package (PYTHONPATH, AMENT_PREFIX_PATH)."""
    site = next((install / "lib").glob("python3*/site-packages"))
    env = default_ros_env(_clean_env(), domain_id=DOMAIN_ID)
    env["PYTHONPATH"] = str(site)
    env["AMENT_PREFIX_PATH"] = str(install)
    return env


def test_installed_package_finds_its_share_files(install, tmp_path) -> None:
    """From the install (not the source tree), config files resolve through the ament index."""
    code = ("import hrp2_suspension, hrp2_suspension.ros_env as r; print(hrp2_suspension.__file__);"
            " print(r.find_share_file('config/mujoco_bridge.yaml'));"
            " print(r.find_share_file('config/fastdds_loopback.xml'))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_installed_env(install),
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    module, bridge_yaml, profile = proc.stdout.split()
    assert Path(module).is_relative_to(install), module
    assert Path(bridge_yaml) == install / "share" / PACKAGE / "config" / "mujoco_bridge.yaml"
    assert Path(profile) == install / "share" / PACKAGE / "config" / "fastdds_loopback.xml"


def test_installed_node_executable_runs(install, tmp_path) -> None:
    """The installed console script starts the node from the install; a bad parameter given on
    the command line makes it exit 2 naming the parameter (no traceback)."""
    env = _installed_env(install)
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(
        install / "share" / PACKAGE / "config" / "fastdds_loopback.xml")
    cmd = [str(install / "lib" / PACKAGE / "stabilizer"), "--ros-args",
           "--params-file", str(install / "share" / PACKAGE / "config" / "stabilizer.yaml"),
           "-p", "use_sim_time:=true", "-p", "damping_gain:=0.0"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 2, f"exit {proc.returncode}\n{out}\n{err}"
    assert "stabilizer.damping_gain" in err, err
    assert "Traceback" not in out + err
