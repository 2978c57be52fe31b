"""Thin ROS 2 adapters around :mod:`cambada_motion.core`: parameters, topics, one core call per cycle."""

import os as _os

# Before numpy is imported (the node modules import it): one BLAS thread. The nodes' and
# their workers' arrays are tiny, and an OpenBLAS pool of one thread per core only spins
# after each call: in the team benchmark the delay-estimation workers' pool threads took
# the CPU from the agents. A value set by the user wins.
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    _os.environ.setdefault(_var, '1')
