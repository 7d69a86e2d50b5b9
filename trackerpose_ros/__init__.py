"""trackerpose_ros: a ROS 2 emulator of a laser-tracker robot-pose measurement rig."""

import os

# The rig's matrices are at most 15 x 15: OpenBLAS's worker threads only spin, and on the two
# cores the rig is sized for they took ~30 % off the compiled offline runner (measured).
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

from trackerpose_ros import compilation  # noqa: E402  (after the BLAS setting, before numpy)

compilation.select()

__version__ = '0.1.0'
