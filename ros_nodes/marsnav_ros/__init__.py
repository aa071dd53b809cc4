"""marsnav_ros: ROS 2 nodes over the marsnav library (all logic lives in marsnav.deploy)."""

import os

# One OpenBLAS thread per node, set before numpy loads (every node module imports it; this package
# is imported first). A node's arrays are a few dozen numbers, which BLAS runs on one thread
# anyway, but OpenBLAS starts a thread per core when it loads: 0.1 s of CPU at each node's start,
# and threads beside the simulator's on the same cores. A value the user set wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
