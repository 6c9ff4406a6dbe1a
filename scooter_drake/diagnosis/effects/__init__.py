"""Candidate physical effects the base model lacks, one per file (see scooter_drake.effects).

Every module of this package is imported here, so a new file with a ``@register``-ed Effect
subclass is all it takes to add a candidate.
"""

import importlib
import pkgutil

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")
