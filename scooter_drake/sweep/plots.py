"""The standard figures of a sweep, written beside its table (PNG).

For each plotted metric: the metric against the first parameter (one line per value of the
second) and, with two or more parameters, a heat map over the first two. The figures come from
:mod:`scooter_drake.viz` (pyplot, axes labelled with SI units); the backend is left as it is
(the CLI selects ``Agg``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

if TYPE_CHECKING:
    from scooter_drake.sweep.spec import SweepSpec

__all__ = ["write_plots"]


def write_plots(table: pd.DataFrame, spec: SweepSpec, out: str | Path) -> list[Path]:
    """Standard figures beside ``out``: for each plotted metric, metric vs the first parameter
    (one line per value of the second), and a heat map over the first two parameters.

    Files: ``<out stem>_<metric>_vs_<first parameter>.png`` and ``<out stem>_<metric>_heatmap.png``;
    returns their paths.
    """
    from scooter_drake.viz import plot_sweep_heatmap, plot_sweep_metric, save_figure

    out = Path(out)
    names = spec.names
    units = {p.name: p.unit for p in spec.parameters}
    paths = []
    for metric in spec.plots:
        by = names[1] if len(names) > 1 else None
        fig = plot_sweep_metric(table, names[0], metric, by=by, units=units)
        paths.append(save_figure(fig, out.with_name(f"{out.stem}_{metric}_vs_{names[0]}.png")))
        if len(names) > 1:
            fig = plot_sweep_heatmap(table, names[0], names[1], metric, units=units)
            paths.append(save_figure(fig, out.with_name(f"{out.stem}_{metric}_heatmap.png")))
    return paths
