"""Modes from a :class:`~scooter_drake.modes.linearization.Linearization`: eigenvalues,
frequencies and damping ratios, kinetic-energy participation, labels and the rider's sway mode.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from scooter_drake.config import SimulationConfig
from scooter_drake.modes.linearization import Linearization, cruise_linearization

__all__ = [
    "MODE_COLUMNS",
    "discrete_to_continuous",
    "modal_parameters",
    "modes_table",
    "sway_mode",
    "cruise_modes",
]

#: Columns of :func:`modes_table`.
MODE_COLUMNS = (
    "frequency_Hz",
    "damping_ratio",
    "dominant_dofs",
    "in_plane_share",
    "rider_share",
    "sway_ratio",
    "label",
)


def discrete_to_continuous(z, time_step_s: float) -> np.ndarray:
    """Continuous eigenvalues ``s = ln(z) / dt`` (principal branch) of discrete ones ``z``."""
    z = np.asarray(z, dtype=complex)
    if not time_step_s > 0.0:
        raise ValueError(f"time_step_s = {time_step_s}: must be > 0")
    with np.errstate(divide="ignore"):
        return np.log(z) / time_step_s


def modal_parameters(s) -> tuple[np.ndarray, np.ndarray]:
    """Frequency [Hz] ``|Im s| / 2 pi`` and damping ratio ``-Re s / |s|`` of eigenvalues ``s``."""
    s = np.asarray(s, dtype=complex)
    frequency = np.abs(s.imag) / (2.0 * math.pi)
    magnitude = np.abs(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        damping = np.where(magnitude > 0.0, -s.real / magnitude, np.nan)
    return frequency, damping


def _dof_label(name: str) -> str:
    """Velocity name without the _w / _v suffix and with left/right merged."""
    for suffix in ("_w", "_v"):
        if name.endswith(suffix) and not name.startswith("trunk_"):
            name = name[: -len(suffix)]
    for side in ("right_", "left_"):
        if name.startswith(side):
            return name[len(side) :] + " (L+R)"
    return name


def _participation(lin: Linearization, phi_v: np.ndarray) -> dict:
    energy = np.real(np.diag(lin.mass_matrix)) * np.abs(phi_v) ** 2
    total = energy.sum()
    shares: dict[str, float] = {}
    for name, e in zip(lin.velocity_names, energy, strict=True):
        label = _dof_label(name)
        shares[label] = shares.get(label, 0.0) + float(e / total)
    return dict(sorted(shares.items(), key=lambda item: -item[1]))


def _in_plane_share(lin: Linearization, phi_v: np.ndarray) -> float:
    in_plane = total = 0.0
    for mass, I_W, J, _ in lin.body_jacobians:
        V = J @ phi_v
        w, v = V[:3], V[3:]
        rot = float(np.real(np.conj(w) @ I_W @ w))
        total += mass * float(np.sum(np.abs(v) ** 2)) + rot
        in_plane += mass * float(abs(v[0]) ** 2 + abs(v[2]) ** 2) + I_W[1, 1] * abs(w[1]) ** 2
    return in_plane / total if total > 0 else float("nan")


def _energy(mass, inertia, J, phi_v) -> float:
    V = J @ phi_v
    w, v = V[:3], V[3:]
    return mass * float(np.sum(np.abs(v) ** 2)) + float(np.real(np.conj(w) @ inertia @ w))


def _rider_shares(lin: Linearization, phi_v: np.ndarray) -> tuple[float, float]:
    """(rider share, sway ratio) of a mode; both 0 for the welded lumped rider.

    rider share: kinetic energy of the rider's motion relative to the deck (deck frame) over
    that plus the scooter's kinetic energy. sway ratio: the part of the rider's relative
    kinetic energy carried by its centre of mass moving fore-aft on the deck,
    ``m |v_com,x|^2 / sum_i (m_i |v_i|^2 + w_i^T I_i w_i)`` (in [0, 1]).
    """
    if lin.rider_com_jacobian is None:
        return 0.0, 0.0
    relative = sum(_energy(m, inertia, J, phi_v) for m, inertia, J in lin.rider_terms)
    scooter = sum(
        _energy(m, inertia, J, phi_v)
        for m, inertia, J, is_rider in lin.body_jacobians
        if not is_rider
    )
    mass = sum(m for m, _, _ in lin.rider_terms)
    com_x = mass * abs(lin.rider_com_jacobian[0] @ phi_v) ** 2
    return float(relative / (relative + scooter)), float(com_x / relative)


def _format_shares(shares: dict, count: int = 4, minimum: float = 0.05) -> str:
    top = [(k, v) for k, v in shares.items() if v >= minimum][:count] or list(shares.items())[:1]
    return ", ".join(f"{k} {100 * v:.0f}%" for k, v in top)


def _label(shares: dict, rider_share: float, has_rider_dofs: bool) -> str:
    """Whole-vehicle modes (the rider moves with the scooter) are named bounce or pitch on the
    tyres; rider modes by their leading DoF."""
    if not has_rider_dofs or rider_share < 0.5:
        vertical = shares.get("deck_z", 0.0) + shares.get("trunk_vz", 0.0)
        pitch = sum(shares.get(k, 0.0) for k in ("deck_pitch", "deck_x", "trunk_wy", "trunk_vx"))
        kind = "bounce" if vertical >= pitch else "pitch"
        who = "scooter + rider" if has_rider_dofs else "deck + rigid rider"
        return f"{who} {kind} (tyres)"
    return "rider: " + next(iter(shares))


def modes_table(
    lin: Linearization,
    *,
    max_frequency_hz: float = 30.0,
    in_plane_only: bool = True,
    min_in_plane_share: float = 0.5,
) -> pd.DataFrame:
    """One row per oscillatory mode below ``max_frequency_hz``, sorted by frequency.

    Columns: frequency_Hz, damping_ratio, dominant_dofs (kinetic-energy shares, text),
    in_plane_share, sway_ratio, label; ``attrs['shares']`` holds each mode's full share dict
    and ``attrs['sway_index']`` the row of the rider's fore-aft sway mode (None without one).
    """
    z, vectors = np.linalg.eig(lin.A)
    s = discrete_to_continuous(z, lin.time_step_s)
    frequency, damping = modal_parameters(s)
    nv = lin.mass_matrix.shape[0]
    rows, all_shares = [], []
    for i in np.argsort(frequency):
        if not (s[i].imag > 0.0 and frequency[i] < max_frequency_hz):
            continue
        phi_v = (lin.basis @ vectors[:, i])[nv:]
        in_plane = _in_plane_share(lin, phi_v)
        if in_plane_only and in_plane < min_in_plane_share:
            continue
        shares = _participation(lin, phi_v)
        rider_share, sway = _rider_shares(lin, phi_v)
        rows.append(
            {
                "frequency_Hz": float(frequency[i]),
                "damping_ratio": float(damping[i]),
                "dominant_dofs": _format_shares(shares),
                "in_plane_share": in_plane,
                "rider_share": rider_share,
                "sway_ratio": sway,
                "label": _label(shares, rider_share, lin.rider_com_jacobian is not None),
            }
        )
        all_shares.append(shares)
    table = pd.DataFrame(rows, columns=list(MODE_COLUMNS))
    # The rider's fore-aft sway: an oscillation of the rider on the scooter (rider share >= 0.5,
    # damping ratio < 0.5) whose relative motion is most a fore-aft CoM motion.
    sway_index = None
    candidates = (table["rider_share"] >= 0.5) & (table["damping_ratio"] < 0.5)
    if candidates.any():
        sway_index = int(table["sway_ratio"].where(candidates, -1.0).to_numpy().argmax())
        table.loc[sway_index, "label"] = "rider fore-aft sway"
    table.attrs["shares"] = all_shares
    table.attrs["sway_index"] = sway_index
    table.attrs["constraint_leak"] = lin.constraint_leak
    table.attrs["removed"] = lin.removed
    return table


def sway_mode(table: pd.DataFrame) -> pd.Series | None:
    """The rider's fore-aft sway mode of a :func:`modes_table` (None for the lumped rider)."""
    index = table.attrs.get("sway_index")
    return None if index is None else table.iloc[index]


def cruise_modes(
    config: SimulationConfig | None = None,
    *,
    saved=None,
    max_frequency_hz: float = 30.0,
    in_plane_only: bool = True,
) -> pd.DataFrame:
    """In-plane oscillatory modes below ``max_frequency_hz`` about steady cruise (25 km/h).

    ``saved``: a cruise state of ``config`` with ``numerics.static_term_period_s = 0``
    (``simulate.cruise_state``; see :func:`cruise_linearization`) to skip re-simulating it.
    See :func:`modes_table` for the columns.
    """
    config = config or SimulationConfig()
    lin = cruise_linearization(config, saved)
    return modes_table(lin, max_frequency_hz=max_frequency_hz, in_plane_only=in_plane_only)
