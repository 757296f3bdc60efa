"""planar_batting_ros: planar batting under shape, pose and impact uncertainty, on ROS 2."""

import os

# OpenBLAS threads make a 1-D dot product of 20,000 floats take ~8 ms instead of ~8 us on a
# busy 2-core machine (measured): our arrays are many and small, and processes, not BLAS
# threads, use the cores. It must be set before numpy loads OpenBLAS, hence here; a value the
# user set wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
