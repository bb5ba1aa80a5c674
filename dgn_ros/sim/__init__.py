"""MuJoCo house simulator and the closed-loop SR/SPL evaluation harness (no rclpy here).

Headless rendering: MuJoCo reads ``MUJOCO_GL`` once, when it is first imported. We default it to
``egl`` (Mesa llvmpipe on a CPU-only machine); set ``MUJOCO_GL=osmesa`` before starting Python to
use OSMesa instead.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
