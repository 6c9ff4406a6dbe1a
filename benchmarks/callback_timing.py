"""The wall time of the Python callbacks in a simulation, shared by the rider benchmarks.

``with instrumented(totals, counts):`` wraps the rider controller's and the tyre system's Python
callbacks so that each call adds its wall time [s] to ``totals`` and 1 to ``counts`` (keyed by a
label), and restores them on exit. Build the diagram inside the block: its ports bind the
callbacks when the systems are made. The tyre step runs inside the first output evaluated each
step (the spatial forces on the old path, the generalized forces on the compiled one), so that
callback carries it.
"""

import collections
import contextlib
import time

from scooter_drake.systems import joint_control, tyre

TARGETS = (
    (joint_control.RiderJointController, "_calc", "S (rider joint controller, Python)"),
    (tyre.TyreSystem, "_CalcSpatialForces", "tyre system (Python step + forces)"),
    (tyre.TyreSystem, "_CalcGeneralizedForces", "tyre system (compiled step + forces)"),
)


@contextlib.contextmanager
def instrumented(totals: collections.Counter, counts: collections.Counter | None = None):
    """Accumulate the callbacks' wall time in ``totals`` [s] (and calls in ``counts``)."""
    counts = collections.Counter() if counts is None else counts
    saved = []
    for cls, name, label in TARGETS:
        original = getattr(cls, name)

        def wrapped(*args, _original=original, _label=label, **kwargs):
            start = time.perf_counter()
            try:
                return _original(*args, **kwargs)
            finally:
                totals[_label] += time.perf_counter() - start
                counts[_label] += 1

        saved.append((cls, name, original))
        setattr(cls, name, wrapped)
    try:
        yield
    finally:
        for cls, name, original in saved:
            setattr(cls, name, original)
