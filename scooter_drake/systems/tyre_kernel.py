"""The tyre step of all wheels as one compiled function (the hot path of :class:`TyreSystem`).

The same model, line by line, as :func:`scooter_drake.systems.tyre.solve_wheel_spin` (the
backward-Euler wheel spin with the Magic Formula force and the Coulomb brake friction at the end
of the step, safeguarded Newton in a bracket, a wheel the brake can hold kept exactly at zero),
the radial spring and the analytic hub kinematics of ``TyreSystem``, and the contact force and
axle torque mapped to generalized forces in closed form. Written once, in the subset of Python
that Numba compiles (scalars, loops, preallocated arrays, no objects), so one call serves both
wheels of a plant step in about 3 us (Numba's dispatch of its arguments included) instead of
19-26 us in Python.

Why Numba: Drake's pip wheel cannot compile a custom C++ system, and a tyre built from Drake's
own symbolic C++ systems ran no faster than Python (docs/results/benchmarks.md); what a step
costs in Python is the interpreter, not the arithmetic. Without Numba installed the same
functions run as plain Python (same results, the old speed).

Layout of the arrays (built once by :func:`pack`): ``mf`` the Magic Formula factors
(:data:`MF_FIELDS`), ``radial`` (unloaded radius [m], vertical stiffness [N/m], vertical damping
[N s/m]), ``hubs`` per wheel (hub x, z in the deck frame [m], spin inertia [kg m^2]), ``spins``
per wheel the spin joint's position index, ``deck`` (x, z, pitch position indices, nq).
"""

from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; this keeps the model usable

    def njit(*args, **kwargs):
        return args[0] if args and callable(args[0]) else (lambda function: function)


# Magic Formula factors in mf (the tyre file's keys; fz0 = FNOMIN * LFZO, c = PCX1 * LCX)
MF_FIELDS = ("fz0", "c", "PDX1", "PDX2", "LMUX", "PEX1", "PEX2", "PEX3", "LEX", "PKX1", "PKX2",
             "PKX3", "LKX", "PHX1", "PHX2", "LHX", "PVX1", "PVX2", "LVX", "PEX4")  # fmt: skip
# Status codes of tyre_step: OK, or 1 + wheel (non-finite input or a negative brake capacity),
# 101 + wheel (force diverged)
OK, BAD_INPUT, DIVERGED = 0, 1, 101
MAX_FZ_N = 1e5  # a normal load above this is a diverged simulation, not a tyre


def pack(tyre, wheels, deck) -> dict:
    """The kernel's constant arrays for ``tyre`` (MagicFormulaLongitudinal), ``wheels``
    (WheelGeometry) and ``deck`` (DeckIndices)."""
    t = tyre
    mf = [t.FNOMIN * t.LFZO, t.PCX1 * t.LCX] + [getattr(t, name) for name in MF_FIELDS[2:]]
    hubs = [[w.hub_in_deck_x_m, w.hub_in_deck_z_m, w.spin_inertia_kgm2] for w in wheels]
    return {
        "mf": np.array(mf, dtype=float),
        "radial": np.array([t.UNLOADED_RADIUS, t.VERTICAL_STIFFNESS, t.VERTICAL_DAMPING]),
        "hubs": np.array(hubs, dtype=float),
        "spins": np.array([w.index_spin for w in wheels], dtype=np.int64),
        "deck": np.array([deck.x, deck.z, deck.pitch, deck.num_positions], dtype=np.int64),
    }


@njit(cache=True)
def coefficients(mf, fz):
    """(B, C, D, E, E4, SHx, SVx) at load ``fz`` [N], as MagicFormulaLongitudinal.coefficients."""
    fz0 = mf[0]
    dfz = (fz - fz0) / fz0
    c = mf[1]
    d = (mf[2] + mf[3] * dfz) * mf[4] * fz
    e = (mf[5] + mf[6] * dfz + mf[7] * dfz * dfz) * mf[8]
    k_slip = fz * (mf[9] + mf[10] * dfz) * math.exp(mf[11] * dfz) * mf[12]
    b = k_slip / (c * d) if c * d != 0.0 else 0.0
    sh = (mf[13] + mf[14] * dfz) * mf[15]
    sv = fz * (mf[16] + mf[17] * dfz) * mf[18] * mf[4]
    return b, c, d, e, mf[19], sh, sv


@njit(cache=True)
def residual(w, co, w0, pitch_rate, v, r, inertia_rate, drive, vx_low):
    """g(w), dg/dw, slip and Fx of the wheel step (tyre._wheel_residual, lever arm = r)."""
    b, c, d, e, e4, sh, sv = co
    abs_v = abs(v)
    spin_speed = (w + pitch_rate) * r
    magnitude = abs(spin_speed)
    if magnitude >= abs_v and magnitude >= vx_low:
        slip = (spin_speed - v) / magnitude
        dslip = r * v * (1.0 if spin_speed > 0.0 else -1.0) / (spin_speed * spin_speed)
    else:
        denominator = abs_v if abs_v > vx_low else vx_low
        slip = (spin_speed - v) / denominator
        dslip = r / denominator
    if d == 0.0:
        force = slope_slip = 0.0
    else:
        kx = slip + sh
        ee = e * (1.0 - e4 * (1.0 if kx > 0.0 else -1.0)) if (e4 != 0.0 and kx != 0.0) else e
        if ee > 1.0:
            ee = 1.0
        bk = b * kx
        phi = bk - ee * (bk - math.atan(bk))
        angle = c * math.atan(phi)
        force = d * math.sin(angle) + sv
        slope_slip = (
            d * math.cos(angle) * c / (1.0 + phi * phi) * b * (1.0 - ee + ee / (1.0 + bk * bk))
        )
    g = inertia_rate * (w - w0) - drive + r * force
    return g, inertia_rate + r * slope_slip * dslip, slip, force


@njit(cache=True)
def wheel_step(mf, fz, w0, pitch_rate, v, r, inertia_rate, drive, capacity, vx_low):
    """(end-of-step relative spin, brake torque, slip, Fx): tyre.solve_wheel_spin's step."""
    if fz > 0.0:
        co = coefficients(mf, fz)
        bound = abs(drive) + capacity + r * (abs(co[2]) + abs(co[6]))
    else:
        co = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        bound = abs(drive) + capacity
    reach = bound / inertia_rate + 1.0
    slip = force = 0.0
    if capacity == 0.0:
        brake = 0.0
        lo, hi = w0 - reach, w0 + reach
    else:
        g0, _, slip0, fx0 = residual(0.0, co, w0, pitch_rate, v, r, inertia_rate, drive, vx_low)
        if abs(g0) <= capacity:
            return 0.0, g0, slip0, fx0
        direction = -1.0 if g0 > 0.0 else 1.0
        brake = -direction * capacity
        far = w0 + direction * reach
        if direction * far <= 0.0:
            far = direction * reach
        lo, hi = (0.0, far) if direction > 0 else (far, 0.0)
        slip, force = slip0, fx0
    tolerance = 1e-7 * (1.0 + bound)
    w = min(max(w0, lo), hi)
    for _ in range(50):  # tyre._safeguarded_newton
        g, slope, slip, force = residual(w, co, w0, pitch_rate, v, r, inertia_rate, drive, vx_low)
        h = g - brake
        if abs(h) <= tolerance:
            break
        if h < 0.0:
            lo = w
        else:
            hi = w
        w_next = w - h / slope if slope > 0.0 else 0.5 * (lo + hi)
        if not (lo < w_next < hi):
            w_next = 0.5 * (lo + hi)
        if hi - lo < 1e-12:
            break
        w = w_next
    return w, brake, slip, force


@njit(cache=True)
def tyre_step(state, commands, mf, radial, hubs, spins, deck, time_step, vx_low, out, tau):
    """Every wheel's step from the plant state [q; v] and the commands (per wheel drive torque,
    brake capacity): ``out`` rows get tyre.STEP_COLUMNS, ``tau`` (size nv) the generalized
    forces of the road forces and axle torques. Returns OK or the status code of the first wheel
    whose input is bad (not finite, a negative brake capacity) or whose force diverged (the
    caller raises, naming it)."""
    ix, iz, ip, nq = deck[0], deck[1], deck[2], deck[3]
    pitch, pitch_rate = state[ip], state[nq + ip]
    cos_p, sin_p = math.cos(pitch), math.sin(pitch)
    unloaded, stiffness, damping = radial[0], radial[1], radial[2]
    tau[:] = 0.0
    for i in range(hubs.shape[0]):
        w0, drive, capacity = state[nq + spins[i]], commands[2 * i], commands[2 * i + 1]
        total = state[iz] + pitch + state[nq + ix] + state[nq + iz] + pitch_rate + w0
        if not math.isfinite(total + drive + capacity) or capacity < 0.0:
            return BAD_INPUT + i
        r_x = cos_p * hubs[i, 0] + sin_p * hubs[i, 1]
        r_z = -sin_p * hubs[i, 0] + cos_p * hubs[i, 1]
        height = state[iz] + r_z
        radius = height if height <= unloaded else unloaded
        fz = 0.0
        if unloaded - height > 0.0:
            fz = stiffness * (unloaded - height) - damping * (state[nq + iz] - pitch_rate * r_x)
            fz = fz if fz >= 0.0 else 0.0
        v = state[nq + ix] + pitch_rate * r_z
        w, brake, slip, fx = wheel_step(
            mf, fz, w0, pitch_rate, v, radius, hubs[i, 2] / time_step, drive, capacity, vx_low
        )
        if not math.isfinite(fx) or fz > MAX_FZ_N:
            return DIVERGED + i
        row = out[i]
        row[0], row[1], row[2], row[3], row[4] = fx, fz, slip, w + pitch_rate, brake
        row[5], row[6], row[7], row[8] = drive + brake, radius, r_x, r_z
        tau[ix] += fx
        tau[iz] += fz
        tau[ip] += fx * (r_z - radius) - fz * r_x
        tau[spins[i]] += drive + brake - radius * fx
    return OK
