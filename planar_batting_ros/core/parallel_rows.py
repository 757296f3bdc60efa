"""Kernels that split their rows over the machine's cores.

A kernel over many independent rows (particles, contact pairs) is compiled with
``parallel=ROWS_IN_PARALLEL`` and runs ``for i in prange(n)`` only from a row count of its own
(``camera.PARALLEL_PROJECTIONS``, ``contact_geometry.PARALLEL_PAIRS``), a plain loop below: the
world's single body or a handful of pairs take less time than waking the other core. Each row
writes only its own outputs, so the results are the serial loop's bit for bit, on any number
of threads (the tests compare a large set with its parts).

Only explicit ``prange`` loops run in parallel: numba's automatic parallelisation of array
expressions is off, so that an ``np.full`` or a comparison of arrays never wakes threads.

Threads: numba's OpenMP layer where the system has libgomp (Debian's gcc does), else its
workqueue. OpenMP's workers busy-wait between parallel regions by default, a core's worth of
spinning taken from the other nodes of the graph (and, on this 2-vCPU machine, from the
calling thread itself: the kernels got slower); ``OMP_WAIT_POLICY=PASSIVE`` makes them sleep.
libgomp reads it when numba loads it, at the first parallel loop, so it is set here at import
unless the caller set it. A process that has run a parallel loop must not ``fork`` without
``exec`` (GNU OpenMP is not fork-safe): parallel runners should start workers with ``spawn``.
The number of threads is numba's, one per core (``NUMBA_NUM_THREADS`` overrides it).
"""

from __future__ import annotations

import os

import numba

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

ROWS_IN_PARALLEL = {"prange": True, "comprehension": False, "reduction": False,
                    "inplace_binop": False, "setitem": False, "numpy": False, "stencil": False,
                    "fusion": False}


def start_threads() -> None:
    """Start numba's threading layer (once; later calls return). numba starts it when a
    parallel kernel is called from Python or compiled, not when one is reached from other
    compiled code and loaded from the cache: the physics step's event loop calls the narrow
    phase from compiled code, and its first parallel loop then crashed the process (a
    segmentation fault). :class:`~planar_batting_ros.core.physics.Simulator` calls this."""
    numba.get_num_threads()
