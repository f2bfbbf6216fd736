"""cgtl_lr: collaborative grasp-and-throw learning (CGTL) in a LeRobot-style package.

Data flow, one subpackage a stage:
    sim -> recorders -> datasets -> physics / policies -> learning -> evaluation
"""

from cgtl_lr.sim.gl import configure as _configure_gl, configure_log as _configure_mujoco_log

__version__ = "0.1.0"

# MuJoCo reads MUJOCO_GL when first imported: choose EGL (or OSMesa) before anything does.
_configure_gl()
# Then its warnings go to stderr only, not to a MUJOCO_LOG.TXT in the current directory.
_configure_mujoco_log()


def _register_envs() -> None:
    import gymnasium as gym

    if "cgtl_lr/GraspThrow-v0" not in gym.registry:
        gym.register(id="cgtl_lr/GraspThrow-v0", entry_point="cgtl_lr.sim.env:GraspThrowEnv")


_register_envs()
