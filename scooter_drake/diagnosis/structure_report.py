"""The result of :func:`~scooter_drake.diagnosis.residual_structure.residual_structure`:
:class:`StructureReport`, its tidy tables (per signal, per signal-feature pair, per
signal-phase, per PSD peak, per decomposition step) and their plain-text summary.

Pure numpy / pandas (no Drake).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

__all__ = [
    "CORRELATION_COLUMNS",
    "FREQUENCY_COLUMNS",
    "PHASE_COLUMNS",
    "STEP_COLUMNS",
    "StructureReport",
]

CORRELATION_COLUMNS = (
    "signal",
    "feature",
    "rank",
    "r",
    "p_value",
    "n_eff",
    "p_value_eff",
    "significant",
)
PHASE_COLUMNS = ("signal", "phase", "n", "time_share", "ss_share", "rms", "mean")
FREQUENCY_COLUMNS = (
    "signal",
    "frequency_hz",
    "welch_bin_hz",
    "bandwidth_hz",
    "power_share",
    "psd_ratio",
)
STEP_COLUMNS = ("signal", "step", "term", "ss_share", "p_value", "counted")


@dataclass
class StructureReport:
    """Result of :func:`~scooter_drake.diagnosis.residual_structure.residual_structure` (tidy
    tables).

    Attributes
    ----------
    signals : pandas.DataFrame
        One row per signal: ``n``, ``mean`` (bias), ``mean_t``, ``mean_p``, ``slope_per_s``
        (drift [unit/s]), ``slope_t``, ``slope_p``, ``rms``, ``sd``, ``noise_sd`` (expected
        sensor sd, NaN when unknown), ``sd_ratio`` (``sd / noise_sd``), ``ljung_box_q``,
        ``ljung_box_p``, ``n_eff``, ``dominant_frequency_hz``, ``dominant_power_share``,
        ``top_feature``, ``top_r``, ``dominant_phase``, ``dominant_phase_share``,
        ``verdict_class`` (``"white"``, ``"white above sensor"``, ``"structured"``),
        ``primary_reason``, ``verdict``.
    correlations : pandas.DataFrame
        One row per signal-feature pair, ranked by ``|r|`` within each signal: ``rank``, ``r``,
        ``p_value`` (i.i.d. samples), ``n_eff``, ``p_value_eff`` (effective sample size),
        ``significant`` (``p_value_eff < alpha / n_features``).
    phases : pandas.DataFrame
        One row per signal-phase: ``n``, ``time_share``, ``ss_share`` (share of the sum of
        squares), ``rms``, ``mean``.
    frequencies : pandas.DataFrame
        One row per significant PSD peak, largest first: ``frequency_hz`` (refined by a
        periodogram search within one Welch bin), ``welch_bin_hz``, ``bandwidth_hz`` (width of
        the group of significant bins), ``power_share`` (of the
        residual's variance, floor removed), ``psd_ratio`` (peak / noise floor).
    steps : pandas.DataFrame
        The verdict's stepwise decomposition: ``signal``, ``step``, ``term``, ``ss_share``
        (share of the sum of squares the term removes), ``p_value``, ``counted``.
    settings : dict
        Parameters used (alpha, lags, fs, segment_s, ...).
    """

    signals: pd.DataFrame
    correlations: pd.DataFrame
    phases: pd.DataFrame
    frequencies: pd.DataFrame
    steps: pd.DataFrame
    settings: dict = field(default_factory=dict)

    def verdict(self, signal: str) -> str:
        """Verdict text of one signal."""
        row = self.signals.loc[self.signals["signal"] == signal]
        if row.empty:
            raise ValueError(f"no signal {signal!r} in the report")
        return str(row["verdict"].iloc[0])

    def summarize(self, top: int = 3) -> str:
        """Plain-text summary: one paragraph per signal.

        Parameters
        ----------
        top : int
            Number of ranked feature correlations listed per signal.

        Returns
        -------
        str
        """
        lines = []
        for _, row in self.signals.iterrows():
            s = row["signal"]
            lines.append(f"{s}: {row['verdict']}")
            noise = (
                f", sensor sd {row['noise_sd']:.3g} (sd ratio {row['sd_ratio']:.2f})"
                if np.isfinite(row["noise_sd"])
                else ""
            )
            lines.append(
                f"  n = {row['n']}, mean {row['mean']:+.3g} (t = {row['mean_t']:.1f}), "
                f"drift {row['slope_per_s']:+.3g}/s (t = {row['slope_t']:.1f}), "
                f"RMS {row['rms']:.3g}, sd {row['sd']:.3g}{noise}"
            )
            lines.append(
                f"  Ljung-Box Q = {row['ljung_box_q']:.1f}, p = {row['ljung_box_p']:.2g}; "
                f"energy mostly in '{row['dominant_phase']}' "
                f"({100 * row['dominant_phase_share']:.0f} % of the sum of squares)"
            )
            peaks = self.frequencies[self.frequencies["signal"] == s]
            if len(peaks):
                txt = ", ".join(
                    f"{p.frequency_hz:g} Hz ({100 * p.power_share:.0f} %)"
                    for p in peaks.head(3).itertuples()
                )
                lines.append(f"  PSD peaks: {txt}")
            corr = self.correlations[self.correlations["signal"] == s].head(top)
            if len(corr):
                txt = ", ".join(
                    f"{c.feature} r = {c.r:+.2f} (p_eff = {c.p_value_eff:.2g})"
                    for c in corr.itertuples()
                )
                lines.append(f"  top correlations: {txt}")
        return "\n".join(lines)
