"""How the package sets MuJoCo up: the offscreen OpenGL backend, and where its log goes.

MuJoCo reads MUJOCO_GL once, when it is imported. On CPU-only machines we want EGL (Mesa's
software rasteriser behind it), with OSMesa as the fallback when no EGL library is present.
`cgtl_lr/__init__.py` calls `configure()` so every entry point gets the same choice; a user's
own MUJOCO_GL always wins.

MuJoCo also appends each warning (a diverging simulation, say) to MUJOCO_LOG.TXT in the
current directory. `configure_log()` turns the file off: the warnings still reach stderr,
where the command that caused them is running, and no stray file is left behind.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

INSTALL_HINT = (
    "Offscreen rendering needs EGL or OSMesa. On Debian/Ubuntu install them with\n"
    "    apt-get install libegl1 libgl1-mesa-dri      # EGL with Mesa (preferred)\n"
    "    apt-get install libosmesa6                   # OSMesa (fallback)\n"
    "then retry, or choose a backend explicitly with MUJOCO_GL=egl|osmesa|glfw."
)


def _loadable(*names: str) -> bool:
    for name in names:
        path = ctypes.util.find_library(name) or name
        try:
            ctypes.CDLL(path)
            return True
        except OSError:
            continue
    return False


def configure() -> str:
    """Set MUJOCO_GL (and PyOpenGL's platform) when unset; return the backend in use."""
    backend = os.environ.get("MUJOCO_GL", "").strip().lower()
    if not backend:
        if _loadable("EGL", "libEGL.so.1"):
            backend = "egl"
        elif _loadable("OSMesa", "libOSMesa.so.8", "libOSMesa.so"):
            backend = "osmesa"
        else:
            backend = "egl"  # nothing found: fail later with INSTALL_HINT, at the first render
        os.environ["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


def configure_log() -> None:
    """MuJoCo's warnings to stderr only, never to MUJOCO_LOG.TXT in the current directory.

    Call after `configure()`: it imports mujoco.
    """
    import mujoco

    config = mujoco.MjLogConfig.get()
    config.logto_file = False
    config.logto_console = True
    config.set()


class RenderingUnavailable(RuntimeError):
    """No offscreen OpenGL context could be created."""


_SHARED = {}


def shared_context(width: int = 1024, height: int = 1024):
    """One offscreen GL context per process, shared by every renderer.

    MuJoCo renders into its own offscreen framebuffer, so one context serves models of any
    size; sharing it also means freeing one renderer can never touch another's GL objects.
    """
    if "context" not in _SHARED:
        _SHARED["context"] = create_context(width, height)
    context = _SHARED["context"]
    context.make_current()
    return context


def create_context(width: int, height: int):
    """An offscreen GL context for the configured backend, or a message saying what to install."""
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.glfw import GLContext
        context = GLContext(width, height)
        context.make_current()
        return context
    except Exception as exc:  # the backends raise ImportError, RuntimeError or library errors
        raise RenderingUnavailable(
            f"could not create an offscreen OpenGL context with MUJOCO_GL={backend} "
            f"({type(exc).__name__}: {exc}).\n{INSTALL_HINT}"
        ) from exc
