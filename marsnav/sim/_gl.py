"""Choose MuJoCo's GL backend before ``mujoco`` is first imported (it reads ``MUJOCO_GL`` then).

On a machine without a display MuJoCo's default (GLFW) cannot open a context, so the default
here is OSMesa (software, always available with ``libosmesa6``); an explicit ``MUJOCO_GL``
(``egl`` for a GPU, ``glfw`` on a desktop) is always respected.
"""

import os


def configure() -> None:
    if "MUJOCO_GL" not in os.environ and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "osmesa"
    backend = os.environ.get("MUJOCO_GL", "")
    if backend in ("osmesa", "egl"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)


configure()
