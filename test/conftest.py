"""Test session setup: keep ROS 2 / DDS traffic on loopback and per-process.

Runs at import time, before any test module imports rclpy, so that every
participant created by the tests uses the shipped loopback Fast DDS profile and
a ROS domain id that does not collide with parallel test runs.
"""

import functools
import os
from pathlib import Path

import pytest

_REPO = Path(__file__).resolve().parent.parent

os.environ.setdefault(
    'FASTRTPS_DEFAULT_PROFILES_FILE', str(_REPO / 'config' / 'fastdds_loopback.xml')
)
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MUJOCO_GL', 'egl')
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))


def pytest_unconfigure(config) -> None:
    """Leave no temp folder behind: with ``tmp_path_retention_policy = failed`` (setup.cfg)
    pytest removes its ``pytest-N`` when every test passed, but not the then empty
    ``pytest-of-<user>`` above it; a failed test's folder stays, and so do its parents."""
    factory = getattr(config, '_tmp_path_factory', None)
    basetemp = getattr(factory, '_basetemp', None) if factory is not None else None
    if basetemp is None:
        return
    for folder in (Path(basetemp), Path(basetemp).parent):
        if not folder.exists():  # pytest removed it (every test passed)
            continue
        try:
            folder.rmdir()  # only when empty
        except OSError:
            return


@functools.cache
def _no_offscreen_gl() -> str | None:
    """Why MuJoCo cannot render offscreen in this process (None: it can). MuJoCo picks its
    OpenGL platform from ``MUJOCO_GL`` when first imported, so the probe's answer is what
    ``frames.render_strip`` gets here."""
    try:
        import mujoco

        model = mujoco.MjModel.from_xml_string("<mujoco/>")
        mujoco.Renderer(model, height=16, width=16).close()
    except Exception as exc:  # noqa: BLE001 - mujoco raises several types (FatalError, ...)
        return (f"no offscreen OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): "
                f"{type(exc).__name__}: {exc}")
    return None


@pytest.fixture(scope="session")
def offscreen_gl() -> None:
    """Skips the test, with the reason, where offscreen OpenGL is missing: what ``report
    --frames`` and the photo strips need (``MUJOCO_GL=egl`` here; osmesa where installed)."""
    reason = _no_offscreen_gl()
    if reason is not None:
        pytest.skip(reason)


@pytest.fixture(scope="session", autouse=True)
def robot_model_cache(tmp_path_factory):
    """The MJCF models built from URDFs (``robots.mjcf``) go to a cache of the session's, not
    the user's ``~/.cache``: every session builds them from scratch, and leaves nothing."""
    folder = tmp_path_factory.mktemp("xdg_cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("XDG_CACHE_HOME", str(folder))
        yield folder / "hrp2_suspension" / "robots"
