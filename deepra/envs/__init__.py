"""MuJoCo environments; importing this package registers them with gymnasium."""

import os

# Headless rgb_array rendering: MuJoCo picks its GL backend when it is first imported, and
# its default (GLFW) needs a display. EGL works without one; set MUJOCO_GL to override.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

import gymnasium as gym  # noqa: E402

ENV_ID = "deepra/CartpoleSwingup-v0"

if ENV_ID not in gym.registry:
    # No TimeLimit wrapper: the env truncates its own 15 s episodes and reports time to go.
    gym.register(id=ENV_ID, entry_point="deepra.envs.cartpole_env:CartpoleSwingupEnv")
