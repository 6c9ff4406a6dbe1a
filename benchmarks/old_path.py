"""The old path of issue 17 as model files, shared by the benchmarks that time old against new.

:data:`OLD_NUMERICS`: the rider's static term S in Python at every plant step, the Python tyre
step applying spatial forces and no work shared between runs (the ``numerics`` switches that
keep the path before issue 17). :func:`model_file` writes the default model of a data set with
body signals (``scooter-drake tune``'s and ``diagnose``'s, the anatomical rider) with given
``numerics``, for a ``--model`` argument or ``tune(model=...)``.
"""

import dataclasses
from pathlib import Path

OLD_NUMERICS = {
    "static_term_period_s": 0.0,
    "tyre_implementation": "python_spatial",
    "reuse_between_runs": False,
}


def model_file(path: Path, numerics: dict) -> Path:
    """``path`` written with the default model, its ``numerics`` changed by ``numerics``."""
    from scooter_drake.config import dump_config
    from scooter_drake.tuning.workflow import load_model

    config = load_model(None)
    config.numerics = dataclasses.replace(config.numerics, **numerics)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dump_config(config))
    return path
