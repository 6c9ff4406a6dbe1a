"""Road friction level: the tyres' peak friction scaled as MF-Tyre's LMUX does (wet, dusty road).

The Magic Formula's peak factor is D = mu Fz with mu = PDX1 (+ load terms) x LMUX, the scaling
factor MF-Tyre provides for another road surface (Pacejka, Tire and Vehicle Dynamics, 2005,
section 4.3.2); the slip stiffness K (LKX) is left as it is, so B = K / (C D) rises as D falls
and the curve keeps its initial slope: the peak force scales exactly with the level, the
locked-wheel force (kappa = -1) slightly less (0.93 x the level at 0.6, from the formula). Dry
asphalt is about 1.0 (the tyre file), wet asphalt 0.5-0.8, wet cobbles or dust 0.3-0.5.

The config holds the tyre as a file path, so :meth:`RoadFriction.configure` writes the tyre file
with LMUX multiplied by the level to a cache folder (``<system temp>/scooter_drake/tyres``; the
name carries the content's SHA-256, the write is atomic: temporary file, then rename; an existing
file of that name is reused) and points ``config.model.tyre_file`` at it. The written file
records the original LMUX in its first line, so configuring an already configured config again
gives the same file (the level is not applied twice).
"""

from __future__ import annotations

import dataclasses
import re
import tempfile
from pathlib import Path

from scooter_drake.config import resolve_model_path
from scooter_drake.effects.base import Effect, EffectParameter, register
from scooter_drake.io import content_addressed_file

CACHE_SUBDIR = ("scooter_drake", "tyres")
_MARKER = "! scooter_drake road_friction: base LMUX = "
_LMUX_LINE = re.compile(r"^(\s*LMUX\s*=\s*)([^$!\s]+)(.*)$", re.IGNORECASE | re.MULTILINE)


def cache_directory() -> Path:
    return Path(tempfile.gettempdir()).joinpath(*CACHE_SUBDIR)


def scaled_tyre_text(text: str, level: float) -> str:
    """The tyre property file ``text`` with LMUX multiplied by ``level`` (and the marker)."""
    lines = text.splitlines()
    if lines and lines[0].startswith(_MARKER):  # already scaled: start from the original
        base = float(lines[0][len(_MARKER) :].split()[0])
        body = "\n".join(lines[1:]) + "\n"
        body = _LMUX_LINE.sub(lambda m: f"{m.group(1)}{base!r}{m.group(3)}", body)
    else:
        matches = _LMUX_LINE.findall(text)
        base = float(matches[-1][1]) if matches else 1.0
        body = text if text.endswith("\n") else text + "\n"
    value = base * level
    if _LMUX_LINE.search(body):
        body = _LMUX_LINE.sub(lambda m: f"{m.group(1)}{value!r}{m.group(3)}", body)
    else:
        body += f"LMUX                     = {value!r}\n"
    return f"{_MARKER}{base!r} (this file: LMUX = {base!r} x {level!r})\n{body}"


def write_scaled_tyre(source: Path, level: float) -> Path:
    """Write (or reuse) the scaled tyre file for ``source`` at ``level``; returns its path."""
    text = scaled_tyre_text(source.read_text(), level)
    stem = source.stem.split("-lmux-")[0]
    return content_addressed_file(cache_directory(), f"{stem}-lmux", ".tir", text)


@register
class RoadFriction(Effect):
    name = "road_friction"
    # It changes the launch: the driven front wheel's slip under the throttle is traction
    # limited (a level of 0.7 moves its speed 160 x its noise in the acceleration, and the
    # rear wheel's 90 x; session 9). Declared after the onset it was fitted on the braking
    # window only, the launch residual it leaves was then taken by a drag area fitted on the
    # record (docs/results/diagnosis-proofs.md). Fitted on the record through the braking.
    acts_before_onset = True
    fitted_through_braking = True
    description = "road friction level: the tyres' peak friction scaled (MF-Tyre LMUX)"
    parameters = (
        EffectParameter(
            "level",
            "1",
            0.3,
            1.2,
            1.0,
            "peak friction relative to the tyre file",
            plausible=(0.3, 1.1),
            source="dry asphalt 1.0 (the tyre file), wet asphalt 0.5-0.8, wet cobbles or dust "
            "0.3-0.5 (Pacejka, Tire and Vehicle Dynamics, 2005, section 4.3.2)",
        ),
    )
    signals = ("omega_rear_radps", "omega_front_radps", "ax_deck_mps2", "speed_mps")

    def configure(self, config, values):
        level = values["level"]
        if level == 1.0:
            return config
        path = write_scaled_tyre(resolve_model_path(config.model.tyre_file), level)
        model = dataclasses.replace(config.model, tyre_file=str(path))
        return dataclasses.replace(config, model=model)
