"""The whole record as evidence for and against each candidate of the forward selection.

:class:`Evidence` holds the floors of a campaign (:mod:`scooter_drake.diagnosis.verdict`) and
the whole-record residual table of the model the selection stands on. A candidate that enters
a forward step is accepted only when its fitted parameters are physically plausible and adding
it refutes no phase of the record; otherwise it is rejected with the reason, and the next
entering candidate of the step is tried.
"""

from __future__ import annotations

import copy
import dataclasses

import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.diagnosis.verdict import (
    Floors,
    implausible_values,
    make_floors,
    record_residuals,
    refutation,
    simulate_records,
    verdict_of,
)


def with_values(config: SimulationConfig, result) -> SimulationConfig:
    """``config`` with the fitted effect parameters of ``result`` (a CandidateResult)."""
    out = copy.deepcopy(config)
    for name, value in zip(result.names, result.x, strict=True):
        effect, parameter = name.split(".", 1)
        out.effects.setdefault(effect, {})[parameter] = float(value)
    return out


@dataclasses.dataclass
class Evidence:
    """Floors, the current model's whole-record residuals, and the candidates rejected."""

    runs: list  # PreparedRun, every run of the campaign (unfiltered)
    signals: list
    speed_factor: dict | None
    floors: Floors
    before: pd.DataFrame  # whole-record residual table of the base model
    current: pd.DataFrame  # ... of the model the selection stands on
    rejected: list = dataclasses.field(default_factory=list)  # dicts, see :meth:`check`
    executor: object = None  # the runs' simulations run in parallel on it (None: in process)

    @classmethod
    def of(cls, model: SimulationConfig, runs, signals, noise, speed_factor, executor=None):
        """The evidence of a campaign, with the whole-record table of the base ``model``."""
        frames = simulate_records(model, runs, speed_factor, executor)
        floors = make_floors(frames, runs, signals, noise)
        table = record_residuals(frames, runs, signals, floors)
        return cls(list(runs), list(signals), speed_factor, floors, table, table, [], executor)

    def table(self, config: SimulationConfig) -> pd.DataFrame:
        """Whole-record residual table of ``config``."""
        frames = simulate_records(config, self.runs, self.speed_factor, self.executor)
        return record_residuals(frames, self.runs, self.signals, self.floors)

    def check(self, name: str, result, on_top: SimulationConfig) -> pd.DataFrame | None:
        """The whole-record table of ``on_top`` with candidate ``name`` at its fitted values,
        or None (recorded in :attr:`rejected`) when it is implausible or refuted."""
        implausible = implausible_values(result)
        if implausible:
            self.rejected.append(
                {"effect": name, "reason": "implausible", "detail": "; ".join(implausible)}
            )
            return None
        table = self.table(with_values(on_top, result))
        worse = refutation(table, self.current)
        if len(worse):
            worse = worse.sort_values("rise_in_floor_variances", ascending=False)
            detail = "; ".join(
                f"{r.signal} in the {r.phase}: residual {r.ratio_without:.2f} -> {r.ratio:.2f} "
                f"x its floor (+{r.rise_in_floor_variances:.1f} floor variances)"
                for r in worse.head(3).itertuples()
            ) + (f"; and {len(worse) - 3} more" if len(worse) > 3 else "")
            self.rejected.append({"effect": name, "reason": "refuted", "detail": detail})
            return None
        return table

    def verdict(self, chosen, final: SimulationConfig):
        """(verdict, adequate, remaining over floor, worst signal, worst phase, final table)."""
        after = self.table(final) if chosen else self.before
        return (*verdict_of(chosen, after), after)
