"""MuJoCo environments; importing this package registers them with gymnasium."""

# MUJOCO_GL (headless EGL rendering) is set in deepra/__init__.py, before mujoco loads.
import gymnasium as gym

ENV_ID = "deepra/CartpoleSwingup-v0"

if ENV_ID not in gym.registry:
    # No TimeLimit wrapper: the env truncates its own 15 s episodes and reports time to go.
    gym.register(id=ENV_ID, entry_point="deepra.envs.cartpole_env:CartpoleSwingupEnv")
