import os

import pytest

import sim  # noqa: F401  (sets MUJOCO_GL before mujoco loads)


def _gl_available() -> tuple[bool, str]:
    import mujoco

    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        mujoco.Renderer(model, 16, 16).close()
        return True, ""
    except Exception as exc:  # noqa: BLE001
        return False, f"no off-screen GL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}"


_GL_OK, _GL_WHY = _gl_available()


def _under_ci() -> bool:
    return os.environ.get("CI", "").lower() == "true"


def pytest_collection_modifyitems(config, items):
    if _GL_OK or _under_ci():
        return  # under CI a rendering test without GL fails in its setup (below) instead of being skipped
    for item in items:
        if "rendering" in item.keywords:
            item.add_marker(pytest.mark.skip(reason=_GL_WHY))


def pytest_runtest_setup(item):
    # CI must render: a missing GL context there is a failure of every rendering test, never a skip or xfail
    if not _GL_OK and _under_ci() and "rendering" in item.keywords:
        pytest.fail(f"CI=true but {_GL_WHY}", pytrace=False)


@pytest.fixture(scope="session")
def small_scene():
    """chase_car with a small camera and texture, for fast tests."""
    from scenes.loader import load_scene

    return load_scene("chase_car", {"camera.width": 320, "camera.height": 240, "environment.texture_px": 512})
