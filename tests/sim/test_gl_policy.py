"""The rendering marker's policy (tests/sim/conftest.py): without GL, skip with a reason locally, fail under CI."""

import os
import subprocess
import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[2]
_RENDERING_TEST = "tests/sim/test_export.py::test_annotation_lines_follow_the_closed_loop_scores_visibility_threshold"


def _pytest_without_gl(ci: str | None) -> subprocess.CompletedProcess:
    # GLX with no X display: a GL backend that cannot make a context on any machine
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "DISPLAY", "WAYLAND_DISPLAY")}
    env.update(MUJOCO_GL="glx", PYTHONPATH=str(_ROOT))
    if ci is not None:
        env["CI"] = ci
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rA", _RENDERING_TEST],
                          cwd=_ROOT, env=env, capture_output=True, text=True, timeout=300)


def test_without_gl_ci_fails_the_rendering_tests():
    res = _pytest_without_gl("true")
    assert res.returncode != 0, res.stdout
    assert "CI=true but no off-screen GL context" in res.stdout and "1 error" in res.stdout, res.stdout
    assert "xfail" not in res.stdout and "skipped" not in res.stdout


def test_without_gl_outside_ci_the_rendering_tests_skip_with_the_reason():
    res = _pytest_without_gl(None)
    assert res.returncode == 0, res.stdout
    assert "1 skipped" in res.stdout and "no off-screen GL context (MUJOCO_GL=glx)" in res.stdout, res.stdout
