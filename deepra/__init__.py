"""deepra: safe, hands-off reinforcement learning with reach-avoid safety filters."""

import os
from importlib.metadata import PackageNotFoundError, version

# Headless rgb_array rendering: MuJoCo picks its GL backend when it is first imported, and
# its default (GLFW) needs a display (without one, creating a renderer aborts the process).
# Set here, before any deepra module imports mujoco; set MUJOCO_GL yourself to override.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

try:
    __version__ = version("deepra")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0"
