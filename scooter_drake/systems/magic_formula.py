"""MF-Tyre 6.2 pure longitudinal slip: the tyre's coefficients, its property file, the slip.

Longitudinal force: MF-Tyre 6.2 pure longitudinal slip (Besselink, Schmeitz, Pacejka, Veh Syst
Dyn 48 (2010) 337-352, doi:10.1080/00423111003748088; Pacejka, Tire and Vehicle Dynamics,
2005, Eq. 4.E9-4.E18), turn slip, camber and combined slip omitted (in-plane braking).
Slip ratio: Vella et al. (2026) Eq. 10, regularised below VXLOW (see :func:`slip_ratio`).
The tyre system that applies it to the plant is :mod:`scooter_drake.systems.tyre`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path


class TyreFileError(ValueError):
    """A tyre property file cannot be used; the message names the file, key and value."""


@dataclasses.dataclass(frozen=True)
class MagicFormulaLongitudinal:
    """MF-Tyre 6.2 pure-longitudinal-slip coefficients and the radial tyre model.

    Field names are the MF-Tyre property-file keys. Units: FNOMIN [N], UNLOADED_RADIUS [m],
    VERTICAL_STIFFNESS [N/m], VERTICAL_DAMPING [N s/m], VXLOW [m/s]; all P* and L* are
    dimensionless (PKX1 in 1/1, i.e. slip stiffness per unit load).
    """

    FNOMIN: float
    UNLOADED_RADIUS: float
    VERTICAL_STIFFNESS: float
    VERTICAL_DAMPING: float = 0.0
    VXLOW: float = 1.0
    PCX1: float = 1.6
    PDX1: float = 1.0
    PDX2: float = 0.0
    PEX1: float = 0.0
    PEX2: float = 0.0
    PEX3: float = 0.0
    PEX4: float = 0.0
    PKX1: float = 20.0
    PKX2: float = 0.0
    PKX3: float = 0.0
    PHX1: float = 0.0
    PHX2: float = 0.0
    PVX1: float = 0.0
    PVX2: float = 0.0
    LFZO: float = 1.0
    LCX: float = 1.0
    LMUX: float = 1.0
    LEX: float = 1.0
    LKX: float = 1.0
    LHX: float = 1.0
    LVX: float = 1.0

    REQUIRED = ("FNOMIN", "UNLOADED_RADIUS", "VERTICAL_STIFFNESS", "PCX1", "PDX1", "PKX1")

    def __post_init__(self):
        for key in (
            "FNOMIN",
            "UNLOADED_RADIUS",
            "VERTICAL_STIFFNESS",
            "PCX1",
            "PDX1",
            "PKX1",
            "VXLOW",
        ):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise TyreFileError(f"tyre parameter {key} = {value!r}: must be finite and > 0")
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not math.isfinite(value):
                raise TyreFileError(f"tyre parameter {field.name} = {value!r}: must be finite")
        if self.VERTICAL_DAMPING < 0:
            raise TyreFileError(f"VERTICAL_DAMPING = {self.VERTICAL_DAMPING!r}: must be >= 0")

    @classmethod
    def from_tir(cls, path: str | Path) -> MagicFormulaLongitudinal:
        """Read the keys this model uses from an MF-Tyre ``.tir`` property file.

        Unknown keys are ignored (a full MF-Tyre file has hundreds); missing required keys, values
        that are not numbers and out-of-range values raise :class:`TyreFileError` naming the file,
        key and value.
        """
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as err:
            raise TyreFileError(f"{path}: cannot read tyre property file ({err})") from err
        names = {f.name for f in dataclasses.fields(cls)}
        values: dict[str, float] = {}
        pattern = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*([^$!]*)")
        for line_number, line in enumerate(text.splitlines(), start=1):
            match = pattern.match(line)
            if not match or match.group(1).upper() not in names:
                continue
            key, raw = match.group(1).upper(), match.group(2).strip()
            try:
                values[key] = float(raw)
            except ValueError:
                raise TyreFileError(
                    f"{path}, line {line_number}: {key} = {raw!r} is not a number"
                ) from None
        missing = [key for key in cls.REQUIRED if key not in values]
        if missing:
            raise TyreFileError(f"{path}: missing required key(s) {', '.join(missing)}")
        try:
            return cls(**values)
        except TyreFileError as err:
            raise TyreFileError(f"{path}: {err}") from None

    def coefficients(self, fz: float) -> tuple[float, float, float, float, float, float, float]:
        """Load-dependent Magic Formula factors (B, C, D, E, E4, SHx, SVx) at ``fz`` [N].

        MF 6.2 pure longitudinal slip, zero camber, nominal inflation pressure (Pacejka 2005,
        Eq. 4.E9-4.E18). E4 is the PEX4 factor applied as E (1 - E4 sign(kappa_x)).
        """
        fz0 = self.FNOMIN * self.LFZO
        dfz = (fz - fz0) / fz0
        c = self.PCX1 * self.LCX
        d = (self.PDX1 + self.PDX2 * dfz) * self.LMUX * fz
        e = (self.PEX1 + self.PEX2 * dfz + self.PEX3 * dfz * dfz) * self.LEX
        k_slip = fz * (self.PKX1 + self.PKX2 * dfz) * math.exp(self.PKX3 * dfz) * self.LKX
        b = k_slip / (c * d) if c * d != 0.0 else 0.0
        sh = (self.PHX1 + self.PHX2 * dfz) * self.LHX
        sv = fz * (self.PVX1 + self.PVX2 * dfz) * self.LVX * self.LMUX
        return b, c, d, e, self.PEX4, sh, sv

    def slip_stiffness(self, fz: float) -> float:
        """Longitudinal slip stiffness K_x = dFx/dkappa at kappa = 0 [N] at load ``fz`` [N]."""
        if fz <= 0.0:
            return 0.0
        dfz = (fz - self.FNOMIN * self.LFZO) / (self.FNOMIN * self.LFZO)
        return fz * (self.PKX1 + self.PKX2 * dfz) * math.exp(self.PKX3 * dfz) * self.LKX

    def fx(self, slip: float, fz: float) -> float:
        """Steady-state longitudinal force Fx [N] at slip ratio ``slip`` [-] and load ``fz`` [N]."""
        if fz <= 0.0:
            return 0.0
        return fx_and_slope(slip, self.coefficients(fz))[0]

    def peak_fx_bound(self, fz: float) -> float:
        """An upper bound of |Fx| [N] at load ``fz`` [N]: the peak factor |D| plus |SVx|."""
        if fz <= 0.0:
            return 0.0
        _, _, d, _, _, _, sv = self.coefficients(fz)
        return abs(d) + abs(sv)


def fx_and_slope(slip: float, coefficients) -> tuple[float, float]:
    """Magic Formula Fx [N] and dFx/dkappa [N] at ``slip`` for :meth:`coefficients` output."""
    b, c, d, e, e4, sh, sv = coefficients
    kx = slip + sh
    if e4 != 0.0 and kx != 0.0:
        e = e * (1.0 - e4 * math.copysign(1.0, kx))
    e = min(e, 1.0)
    bk = b * kx
    phi = bk - e * (bk - math.atan(bk))
    angle = c * math.atan(phi)
    dphi = b * (1.0 - e + e / (1.0 + bk * bk))
    return d * math.sin(angle) + sv, d * math.cos(angle) * c / (1.0 + phi * phi) * dphi


def slip_ratio(spin_speed_mps: float, forward_speed_mps: float, low_speed_mps: float) -> float:
    """Longitudinal slip ratio, Vella et al. (2026) Eq. 10, regularised near standstill.

    Eq. 10 reads kappa = 1 - V/(Omega r_e) when Omega r_e >= V and kappa = Omega r_e / V - 1
    otherwise; both branches equal (Omega r_e - V) / max(Omega r_e, V). Near standstill the
    denominator is kept at least ``low_speed_mps`` (the tyre file's VXLOW), so the slip stays
    finite and, below that speed, the force acts as a stiff viscous damper on the slip speed.

    Parameters
    ----------
    spin_speed_mps : Omega r_e, circumferential speed of the tyre [m/s].
    forward_speed_mps : V_x, forward speed of the wheel centre over the road [m/s].
    low_speed_mps : regularisation speed [m/s] (> 0).
    """
    denominator = max(abs(spin_speed_mps), abs(forward_speed_mps), low_speed_mps)
    return (spin_speed_mps - forward_speed_mps) / denominator


def implicit_low_speed(
    vx_low: float, slip_stiffness_sum_N: float, vehicle_mass_kg: float, time_step_s: float
) -> float:
    """Regularisation speed that makes the low-speed tyre force an implicit (backward-Euler) damper.

    Below the regularisation speed v_low the tyre force is linear in the slip speed,
    Fx = C_kappa (Omega r - V) / v_low: a viscous damper of rate c = C_kappa / v_low acting on the
    vehicle's forward speed. Applied explicitly it is unstable once dt c / m > 2 (a locked wheel
    at standstill then chatters). The backward-Euler damper force is c / (1 + dt c / m) times the
    slip speed, which is the same law with v_low replaced by v_low + dt sum(C_kappa) / m. Using
    that speed makes the explicit force equal the implicit one for the vehicle mass m, at any time
    step; above v_low nothing changes.

    Parameters
    ----------
    vx_low : the tyre file's VXLOW [m/s].
    slip_stiffness_sum_N : sum over the wheels of the slip stiffness C_kappa at static load [N].
    vehicle_mass_kg : mass moving with the deck in the forward direction [kg].
    time_step_s : plant time step [s].
    """
    return vx_low + time_step_s * slip_stiffness_sum_N / vehicle_mass_kg
