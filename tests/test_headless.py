"""Choosing MuJoCo's OpenGL backend for a replay without a display (`evolve.viz.headless`).

The tries of each backend (child processes) are replaced by their verdicts here; the real ones
run in `tests/test_mujoco_replay.py`.
"""

import os

import pytest

from evolve.errors import UsageError
from evolve.viz import headless


@pytest.fixture
def no_display(monkeypatch):
    """Linux with no display and no `MUJOCO_GL`; yields the backends tried, in order."""
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(headless.sys, "platform", "linux")
    tried = []

    def works(*good):
        def attempt(backend):
            tried.append(backend)
            return (0, "") if backend in good else (1, f"{backend} failed")

        monkeypatch.setattr(headless, "_try", attempt)

    yield works, tried


@pytest.mark.parametrize("good, chosen", [(("egl", "osmesa"), "egl"), (("osmesa",), "osmesa")])
def test_without_a_display_the_first_headless_backend_that_works_is_chosen(
    no_display, good, chosen
):
    works, tried = no_display
    works(*good)
    headless.prepare("Hopper-v5")
    assert os.environ["MUJOCO_GL"] == chosen
    assert tried == list(headless.HEADLESS[: headless.HEADLESS.index(chosen) + 1])


def test_when_no_backend_works_one_line_says_what_to_install(no_display):
    works, _ = no_display
    works()
    with pytest.raises(UsageError) as error:
        headless.prepare("Hopper-v5")
    message = str(error.value)
    assert "\n" not in message and "MUJOCO_GL" not in os.environ
    assert "(egl: egl failed; osmesa: osmesa failed)" in message
    assert "apt-get install libegl1" in message and "apt-get install libosmesa6" in message


def test_a_users_own_mujoco_gl_is_never_changed_only_checked(no_display, monkeypatch):
    works, tried = no_display
    works("egl")
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    with pytest.raises(UsageError, match=r"^MUJOCO_GL=osmesa cannot render Hopper-v5 here"):
        headless.prepare("Hopper-v5")
    assert os.environ["MUJOCO_GL"] == "osmesa" and tried == ["osmesa"]
    monkeypatch.setenv("MUJOCO_GL", "EGL")
    with pytest.raises(UsageError, match="MUJOCO_GL=EGL: gymnasium's MuJoCo renderer takes"):
        headless.prepare("Hopper-v5")


def test_with_a_display_or_for_other_envs_nothing_is_tried(no_display, monkeypatch):
    works, tried = no_display
    works()
    headless.prepare("CartPole-v1")
    monkeypatch.setenv("WAYLAND_DISPLAY", "wayland-0")
    headless.prepare("Hopper-v5")
    assert tried == [] and "MUJOCO_GL" not in os.environ
    assert os.environ["SDL_VIDEODRIVER"] == "dummy"
