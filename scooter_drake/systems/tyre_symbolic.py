"""The tyres of :mod:`scooter_drake.systems.tyre` built from Drake C++ systems: no Python per step.

The same model as :class:`~scooter_drake.systems.tyre.TyreSystem` (hub kinematics, radial
spring-damper Fz, the backward-Euler wheel-spin step with the Magic Formula and Coulomb brake
friction at end-of-step spin), written as ``drake::symbolic`` expressions and evaluated by a chain
of ``SymbolicVectorSystem`` s inside one sub-diagram named ``tyres``::

    plant state --select (MatrixGain)--+
    wheel torque commands -------------+--mux--> kinematics --> coefficients --> hold
        --> bracket --split--> [u, lo, hi] --> evaluate_1 --> step_1 --> ... --> newton_N
                           +-> constants ---- (muxed into every Newton stage and the result)
        --> result --+--mux--> outputs --> demux;  newton_converged --> newton_monitor (log)
    kinematics ------+

A chain, not one expression: Drake evaluates an expression as a tree (a value used twice is
computed twice); each stage's output is cached, so the next stage sees plain variables. Cost
(pydrake 1.51, one core): a stage 0.35 us + 58 ns per input and 50 ns per output value, a
Multiplexer 0.5 us, a Magic Formula 0.45 us; ``if_then_else`` evaluates only the branch taken.

The step per wheel is that of :func:`~scooter_drake.systems.tyre.solve_wheel_spin` and
``_safeguarded_newton``:

* ``hold``, ``bracket``: |g(0)| <= capacity holds the wheel at w = 0 exactly (brake torque
  g(0)); otherwise full friction opposes the spin and the root lies on that side of 0; without
  brake, within reach of the current spin. Newton starts from the current spin, clamped, in
  u = (w + pitch_rate) r / den with the residual scaled, H = h / tol (an affine change of
  variable and a scaling: the same steps; |H| <= 1 is |h| <= tol): five constants per wheel.
* ``newton_iterations`` steps of ``_safeguarded_newton``: stop once |H| <= 1 (the bracket
  collapses onto the iterate; lo = hi is done), else shrink the bracket by the sign of H, take
  the Newton step, bisect when it leaves the bracket or the slope is not positive. The first
  ``evaluate_stages`` steps (most wheels still iterating) are two stages (``evaluate_k``: H and
  slope once, ``step_k``: the update), the others one (``newton_k``: H written out where used,
  cheaper once most wheels are done). Python's stop at a bracket < 1e-12 rad/s is not copied.
* ``result``: slip and Fx at the end-of-step spin, and the check of that last iterate: N stages
  reproduce every Python step of at most N + 1 evaluations of h (the same iterates up to
  rounding). N = 8 from Python's evaluations per step: at most 4 on the paper's maneuvers at
  2 ms (5 at 5 ms), 9 on the grid of tests/test_tyre_symbolic.py at 2 ms (10 at 5 ms), up to 36
  on random states far from a simulation. A longer step is flagged ``newton_converged`` = 0,
  logged every plant step (``newton_monitor``), and ``simulate.run`` raises
  SimulationDivergedError naming wheel and time: never a silently wrong step.
* ``outputs``: ``tyre_forces`` (TYRE_FORCE_FIELDS per wheel, as the Python system),
  ``axle_torques`` (drive + realised brake, for the plant's actuation input) and
  ``generalized_forces``: the contact force (fx, 0, fz) in the plant's generalized forces, in
  closed form (the deck is planar): deck_x gets fx, deck_z fz, deck_pitch the moment about the
  pitch axis, fx (r_z - r) - fz r_x, with (r_x, r_z) the hub from the deck origin in world and
  r the rolling radius, and the wheel's spin joint -r fx (tests/test_tyre_symbolic.py checks
  this against Drake's Jacobian).

A non-finite state cannot raise here: the simulation's divergence check reports it (and a
non-finite residual is flagged as not converged).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.symbolic import (
    Expression,
    Variable,
    atan,
    cos,
    exp,
    if_then_else,
    logical_and,
    logical_not,
    sin,
)
from pydrake.symbolic import abs as sym_abs
from pydrake.symbolic import max as sym_max
from pydrake.symbolic import min as sym_min
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Demultiplexer,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    SymbolicVectorSystem,
)

from scooter_drake.systems.magic_formula import MagicFormulaLongitudinal
from scooter_drake.systems.tyre import DeckIndices, WheelGeometry

DEFAULT_NEWTON_ITERATIONS = 8
DEFAULT_EVALUATE_STAGES = 2

# Named quantities per wheel between the stages (a stage's variables are named key + wheel).
_DECK = ("z", "pitch", "vx", "vz", "p")  # deck state entries read from the plant, shared
_KINEMATICS = ("r", "v", "fz", "rx", "rzr", "p", "w0", "drive", "cap")
_COEFFICIENTS = ("r", "p", "v", "w0", "drive", "cap", "den", "ib", "id", "bound")
_ITERATE = ("u", "lo", "hi")  # the Newton iterate and its bracket
_CONSTANTS = ("vn", "ib", "iK", "A", "iG")  # of the scaled residual (+ the carried coefficients)
_EXTRAS = ("den", "tol", "id", "brake", "held")  # for the result only
_RESULT = ("fx", "slip", "s", "brake", "done")


@dataclasses.dataclass(frozen=True)
class _Block:
    """A run of an input vector: ``names`` once (shared) or once per wheel, wheel-major."""

    names: tuple[str, ...]
    per_wheel: bool = True
    prefix: str = ""  # of the keys (the variables of a block read twice)


class _Stages:
    """Adds ``SymbolicVectorSystem`` s whose inputs and outputs are named quantities."""

    def __init__(self, builder: DiagramBuilder, wheels: int):
        self.builder = builder
        self.wheels = wheels

    def variables(self, blocks):
        """(flat list of Variables, per-wheel dicts of them) for an input made of ``blocks``."""
        flat, by_wheel = [], [{} for _ in range(self.wheels)]
        for block in blocks:
            if block.per_wheel:
                for i in range(self.wheels):
                    for key in block.names:
                        key = block.prefix + key
                        by_wheel[i][key] = Variable(f"{key}{i}")
                        flat.append(by_wheel[i][key])
            else:
                for key in block.names:
                    shared = Variable(key)
                    flat.append(shared)
                    for values in by_wheel:
                        values[key] = shared
        return flat, by_wheel

    def add(self, name, upstream, blocks, body, out_names):
        """A stage reading ``upstream`` (laid out as ``blocks``) and computing, per wheel i,
        ``body(values_i, i)[key]`` for ``key`` in ``out_names``: a tuple of names (outputs
        wheel-major) or a list of such tuples (output blocks, each wheel-major)."""
        out_blocks = out_names if isinstance(out_names, list) else [out_names]
        flat, by_wheel = self.variables(blocks)
        results = [body(values, i) for i, values in enumerate(by_wheel)]
        outputs = [
            _expression(result[key]) for names in out_blocks for result in results for key in names
        ]
        return self.system(name, upstream, flat, outputs)

    def system(self, name, upstream, inputs, outputs):
        system = self.builder.AddSystem(
            SymbolicVectorSystem(input=np.array(inputs), output=np.array(outputs))
        )
        system.set_name(name)
        self.builder.Connect(upstream, system.get_input_port())
        return system.get_output_port()

    def mux(self, name, ports):
        mux = self.builder.AddSystem(Multiplexer([port.size() for port in ports]))
        mux.set_name(name)
        for number, port in enumerate(ports):
            self.builder.Connect(port, mux.get_input_port(number))
        return mux.get_output_port()


class _Model:
    """The tyre's constants and the expressions of the model, shared by the stages."""

    def __init__(self, tyre: MagicFormulaLongitudinal, time_step: float, low_speed: float):
        self.tyre = tyre
        self.c = tyre.PCX1 * tyre.LCX
        self.e4 = tyre.PEX4
        self.vx_low = low_speed
        self.time_step = time_step
        # Load-dependent coefficients travel along the chain; the others enter as numbers.
        self.carried = tuple(
            name
            for name, varies in (
                ("e", tyre.PEX2 != 0.0 or tyre.PEX3 != 0.0),
                ("sh", tyre.PHX1 != 0.0 or tyre.PHX2 != 0.0),
                ("sv", tyre.PVX1 != 0.0 or tyre.PVX2 != 0.0),
            )
            if varies
        )
        # The others are numbers (sh and sv are then zero; e is its value at any load).
        self.constants = {"e": tyre.PEX1 * tyre.LEX, "sh": 0.0, "sv": 0.0}

    def load_terms(self, fz) -> dict:
        """B, D and the E, SHx, SVx of :meth:`MagicFormulaLongitudinal.coefficients` at load
        ``fz`` (all zero when fz <= 0, as the Python solver's missing coefficients)."""
        t = self.tyre
        fz0 = t.FNOMIN * t.LFZO
        dfz = (fz - fz0) / fz0
        loaded = fz > 0.0
        d = (t.PDX1 + t.PDX2 * dfz) * t.LMUX * fz
        k_slip = fz * (t.PKX1 + t.PKX2 * dfz) * exp(t.PKX3 * dfz) * t.LKX
        cd = self.c * d
        terms = {
            "d": if_then_else(loaded, d, 0.0),
            "b": if_then_else(logical_and(loaded, cd != 0.0), k_slip / cd, 0.0),
            "e": (t.PEX1 + t.PEX2 * dfz + t.PEX3 * dfz * dfz) * t.LEX,
            "sh": (t.PHX1 + t.PHX2 * dfz) * t.LHX,
            "sv": fz * (t.PVX1 + t.PVX2 * dfz) * t.LVX * t.LMUX,
        }
        for name in ("e", "sh", "sv"):
            if name in self.carried:
                terms[name] = if_then_else(loaded, terms[name], 0.0)
            else:
                terms[name] = self.constants[name]
        return terms

    def magic_formula(self, co: dict, slip):
        """(Fx, dFx/dkappa) at slip ratio ``slip``: :func:`fx_and_slope` as expressions.

        ``co`` holds B and D as their reciprocals ``ib``, ``id`` (Drake evaluates a division
        several times faster than a product), and the load-dependent coefficients carried."""
        co = {**self.constants, **co}
        kx = slip + co["sh"]
        e = co["e"]
        if self.e4 != 0.0:
            e = if_then_else(
                kx > 0.0,
                e * (1.0 - self.e4),
                if_then_else(kx < 0.0, e * (1.0 + self.e4), e),
            )
        ee = min(e, 1.0) if isinstance(e, float) else sym_min(e, 1.0)
        bk = kx / co["ib"]
        phi = bk - ee * (bk - atan(bk))
        angle = atan(phi) / (1.0 / self.c)
        force = sin(angle) / co["id"] + co["sv"]
        slope = (cos(angle) / (1.0 / self.c) / (1.0 + phi**2) / co["id"] / co["ib"]) * (
            1.0 - ee + ee / (1.0 + bk**2)
        )
        return force, slope

    def slip(self, values, spin):
        """Slip ratio of ``spin`` = Omega r over the hub speed, regularised (Eq. 10)."""
        return (spin - values["v"]) / sym_max(sym_abs(spin), values["den"])

    def inertia_rate(self, wheel: WheelGeometry) -> float:
        return wheel.spin_inertia_kgm2 / self.time_step


def _expression(value) -> Expression:
    """``value`` (a number, Variable or Expression) as an Expression."""
    return value if isinstance(value, Expression) else Expression(value)


def _kinematics(model: _Model, wheels):
    """Stage body: hub kinematics and the radial spring-damper load (``hub_kinematics`` and
    ``TyreSystem._CalcStep``)."""
    t = model.tyre

    def body(x, i):
        wheel = wheels[i]
        c, s = cos(x["pitch"]), sin(x["pitch"])
        hx, hz = wheel.hub_in_deck_x_m, wheel.hub_in_deck_z_m
        r_x, r_z = c * hx + s * hz, -s * hx + c * hz
        height = x["z"] + r_z
        radius = sym_min(height, t.UNLOADED_RADIUS)
        deflection = t.UNLOADED_RADIUS - height
        spring = t.VERTICAL_STIFFNESS * deflection - t.VERTICAL_DAMPING * (x["vz"] - x["p"] * r_x)
        return {
            "r": radius,
            "v": x["vx"] + x["p"] * r_z,
            "fz": if_then_else(deflection > 0.0, sym_max(spring, 0.0), 0.0),
            "rx": r_x,
            "rzr": r_z - radius,
            "p": x["p"],
            "w0": x["w0"],
            "drive": x["drive"],
            "cap": x["cap"],
        }

    return body


def _reciprocal(value):
    """1 / value, and infinity for 0 (a zero coefficient then multiplies as 0)."""
    return if_then_else(value != 0.0, 1.0 / value, np.inf)


def _coefficients(model: _Model, wheels):
    """Stage body: load-dependent coefficients (B and D as reciprocals) and the torque bound of
    ``solve_wheel_spin``."""

    def body(x, i):
        terms = model.load_terms(x["fz"])
        bound = (
            sym_abs(x["drive"]) + x["cap"] + x["r"] * (sym_abs(terms["d"]) + sym_abs(terms["sv"]))
        )
        out = {key: x[key] for key in ("r", "p", "v", "w0", "drive", "cap")}
        out.update({key: terms[key] for key in model.carried})
        out.update(
            den=sym_max(sym_abs(x["v"]), model.vx_low),
            ib=_reciprocal(terms["b"]),
            id=_reciprocal(terms["d"]),
            bound=bound,
        )
        return out

    return body


def _hold(model: _Model, wheels):
    """Stage body: g(0), the residual of the wheel held at zero relative spin."""

    def body(x, i):
        spin0 = x["p"] * x["r"]  # (0 + pitch rate) r
        force0, _ = model.magic_formula(x, model.slip(x, spin0))
        g0 = model.inertia_rate(wheels[i]) * (0.0 - x["w0"]) - x["drive"] + x["r"] * force0
        return dict(x, g0=g0)

    return body


def _bracket(model: _Model, wheels):
    """Stage body: the brake decision and the bracket of the root, as in ``solve_wheel_spin``,
    in the scaled spin u = (w + pitch_rate) r / den that the Newton stages iterate on, and the
    constants of the scaled residual H(u) = u / iK - A + F(slip(u)) / tol."""

    def body(x, i):
        rate = model.inertia_rate(wheels[i])
        g0, cap, w0, r, p, den = x["g0"], x["cap"], x["w0"], x["r"], x["p"], x["den"]
        no_brake = cap <= 0.0
        held = logical_and(logical_not(no_brake), sym_abs(g0) <= cap)
        direction = if_then_else(g0 > 0.0, -1.0, 1.0)  # of the spin, opposed by friction
        reach = x["bound"] / rate + 1.0
        far = w0 + direction * reach
        far = if_then_else(direction * far <= 0.0, direction * reach, far)
        lo = if_then_else(no_brake, w0 - reach, if_then_else(g0 > 0.0, far, 0.0))
        hi = if_then_else(no_brake, w0 + reach, if_then_else(g0 > 0.0, 0.0, far))
        brake = if_then_else(no_brake, 0.0, -direction * cap)
        # h(w) / r = k s - a + Fx with s = (w + p) r, k = rate / r^2; H = h / tol in u = s / den
        tol = 1e-7 * (1.0 + x["bound"]) / r
        scale = r / den
        start = if_then_else(held, p * scale, (sym_min(sym_max(w0, lo), hi) + p) * scale)
        out = {
            "u": start,
            "lo": if_then_else(held, start, (lo + p) * scale),  # lo = hi: done
            "hi": if_then_else(held, start, (hi + p) * scale),
            "vn": x["v"] / den,
            "ib": x["ib"],
            "iK": r * r / rate * tol / den,
            "A": (rate * p + rate * w0 + x["drive"] + brake) / r / tol,
            "iG": x["id"] * tol,
            "den": den,
            "tol": tol,
            "id": x["id"],
            "brake": if_then_else(held, g0, brake),
            "held": if_then_else(held, 1.0, 0.0),
        }
        for name in model.carried:  # sv enters H scaled as F
            out[name] = x[name] / tol if name == "sv" else x[name]
        return out

    return body


def _scaled(x) -> dict:
    """The Magic Formula coefficients of the scaled residual H (D / tol as 1 / iG)."""
    return {key: x[key] for key in x if key in ("ib", "e", "sh", "sv")} | {"id": x["iG"]}


def _slip(x, u):
    """Slip ratio at scaled spin u: (s - v) / max(|s|, den) with s = u den."""
    return (u - x["vn"]) / sym_max(sym_abs(u), 1.0)


def _residual(model: _Model, x, u):
    """(H(u), dH/du): the scaled residual of the wheel step and its slope."""
    force, slope_slip = model.magic_formula(_scaled(x), _slip(x, u))
    dslip = if_then_else(sym_abs(u) >= 1.0, x["vn"] / u / sym_abs(u), 1.0)
    return u / x["iK"] - x["A"] + force, 1.0 / x["iK"] + slope_slip * dslip


def _update(u, lo, hi, h, slope) -> dict:
    """One step of ``_safeguarded_newton`` from u with H(u) = h, dH/du = slope: |H| <= 1
    collapses the bracket onto u (lo = hi: done); otherwise u becomes the bracket's lower end
    (H < -1) or upper end (H > 1) and a Newton step leaving it, or a slope <= 0, bisects. With
    H < -1 and slope > 0 the step moves up, so only the upper end is checked (a step rounding
    to u itself is taken: u then stays, flagged unconverged); h and slope are evaluated few
    times on any path (``_newton`` writes them out in full)."""
    newton = u - h / slope  # evaluated only when slope > 0 (the interpreter raises on x / 0)
    up = (u + hi) / 2.0
    up = if_then_else(slope > 0.0, if_then_else(newton < hi, newton, up), up)
    down = (lo + u) / 2.0
    down = if_then_else(slope > 0.0, if_then_else(lo < newton, newton, down), down)
    return {
        "u": if_then_else(h <= 1.0, if_then_else(h >= -1.0, u, up), down),  # NaN: down
        "lo": if_then_else(h <= 1.0, u, lo),
        "hi": if_then_else(h >= -1.0, u, hi),
    }


def _evaluate(model: _Model):
    """Stage body: H and dH/du at the iterate (skipped once the bracket is collapsed)."""

    def body(x, i):
        done = x["lo"] >= x["hi"]
        h, slope = _residual(model, x, x["u"])
        return dict(x, h=if_then_else(done, 0.0, h), slope=if_then_else(done, 1.0, slope))

    return body


def _step(x, i):
    """Stage body: the update of an ``_evaluate`` stage's H and slope."""
    return dict(x, **_update(x["u"], x["lo"], x["hi"], x["h"], x["slope"]))


def _newton(model: _Model):
    """Stage body: ``_evaluate`` and ``_step`` in one stage, H and its slope written out in each
    place they are used (cheaper where most wheels are already done)."""

    def body(x, i):
        done = x["lo"] >= x["hi"]
        h, slope = _residual(model, x, x["u"])
        step = _update(x["u"], x["lo"], x["hi"], h, slope)
        return dict(x, **{key: if_then_else(done, x[key], step[key]) for key in _ITERATE})

    return body


def _result(model: _Model):
    """Stage body: slip, Fx at the end-of-step spin, flag (2 held, 1 converged, 0 not)."""

    def body(x, i):
        u = x["u"]
        slip = _slip(x, u)
        true = dict(x, sv=x["sv"] * x["tol"]) if "sv" in x else x
        force, _ = model.magic_formula(true, slip)
        h, _ = _residual(model, x, u)
        # done (lo = hi) or |H| <= 1 (NaN: not converged); if_then_else is lazy, logical_or not
        converged = if_then_else(x["lo"] >= x["hi"], 1.0, if_then_else(sym_abs(h) <= 1.0, 1.0, 0.0))
        flag = if_then_else(x["held"] > 0.5, 2.0, converged)
        return {"fx": force, "slip": slip, "s": u * x["den"], "brake": x["brake"], "done": flag}

    return body


def _outputs(stages: _Stages, upstream, deck: DeckIndices, wheels):
    """Stage: ``tyre_forces``, ``axle_torques``, ``generalized_forces`` and ``newton_converged``
    (concatenated) from the result and the kinematics of every wheel."""
    flat, x = stages.variables([_Block(_RESULT), _Block(_KINEMATICS)])
    tau = [Expression(0.0)] * deck.num_velocities
    forces, axle, converged = [], [], []
    for i, wheel in enumerate(wheels):
        fx, fz = x[i]["fx"], x[i]["fz"]
        # Absolute spin: the pitch rate when held (w = 0 exactly), else s / r = w + pitch rate.
        omega = if_then_else(x[i]["done"] > 1.5, x[i]["p"], x[i]["s"] / x[i]["r"])
        forces += [fx, fz, x[i]["slip"], omega, x[i]["brake"]]
        axle.append(x[i]["drive"] + x[i]["brake"])
        converged.append(if_then_else(x[i]["done"] > 0.5, 1.0, 0.0))
        # The contact point's velocity, v_C = (vx + pitch_rate (r_z - r) - spin_rate r, 0,
        # vz - pitch_rate r_x), is linear in v: the generalized forces are its Jacobian^T F.
        tau[deck.x] = tau[deck.x] + fx
        tau[deck.z] = tau[deck.z] + fz
        tau[deck.pitch] = tau[deck.pitch] + fx * x[i]["rzr"] - fz * x[i]["rx"]
        tau[wheel.index_spin] = tau[wheel.index_spin] - x[i]["r"] * fx
    outputs = [_expression(value) for value in forces + axle + tau + converged]
    port = stages.system("outputs", upstream, flat, outputs)
    sizes = [len(forces), len(axle), len(tau), len(converged)]
    demux = stages.builder.AddSystem(Demultiplexer(sizes))
    demux.set_name("split_outputs")
    stages.builder.Connect(port, demux.get_input_port())
    return [demux.get_output_port(k) for k in range(len(sizes))]


def _newton_chain(stages: _Stages, model: _Model, wheels, port, iterations, evaluate_stages):
    """The bracket, ``iterations`` Newton steps (the first ``evaluate_stages`` as ``evaluate``
    and ``step`` stages, the others as one ``newton`` stage; each passes the constants on, which
    costs less than a Multiplexer per stage) and the result."""
    held = _COEFFICIENTS + model.carried + ("g0",)
    chain = _ITERATE + _CONSTANTS + model.carried
    bracket = stages.add("bracket", port, [_Block(held)], _bracket(model, wheels), [chain, _EXTRAS])
    port, blocks = bracket, [_Block(chain), _Block(_EXTRAS)]
    evaluated = chain + ("h", "slope")
    for k in range(iterations):
        if k < evaluate_stages:
            port = stages.add(f"evaluate_{k + 1}", port, blocks, _evaluate(model), evaluated)
            port = stages.add(f"step_{k + 1}", port, [_Block(evaluated)], _step, chain)
        else:
            port = stages.add(f"newton_{k + 1}", port, blocks, _newton(model), chain)
        blocks = [_Block(chain)]
    if iterations:  # the extras from the bracket (its chain block unused)
        port = stages.mux("result_inputs", [port, bracket])
        blocks += [_Block(chain, prefix="start_"), _Block(_EXTRAS)]
    return stages.add("result", port, blocks, _result(model), _RESULT)


def _monitor(builder: DiagramBuilder, converged, time_step: float):
    """A log of ``newton_converged`` at every plant step (:meth:`SymbolicTyres.newton_failures`).
    Not a discrete system: its update would read the tyres at the plant's new state before the
    time advances, and the chain would run twice a step (measured: +45 us a step)."""
    logger = LogVectorOutput(converged, builder, time_step)
    logger.set_name("newton_monitor")
    return logger


def _state_selector(deck: DeckIndices, wheels) -> MatrixGain:
    """[z, pitch, vx, vz, pitch_rate, spin rate of each wheel] from the plant state [q; v]."""
    nq = deck.num_positions
    rows = [deck.z, deck.pitch, nq + deck.x, nq + deck.z, nq + deck.pitch]
    rows += [nq + wheel.index_spin for wheel in wheels]
    select = np.zeros((len(rows), nq + deck.num_velocities))
    select[np.arange(len(rows)), rows] = 1.0
    system = MatrixGain(select)
    system.set_name("select_state")
    return system


class SymbolicTyres(Diagram):
    """The tyres of all wheels as a sub-diagram of Drake C++ systems (see the module docstring).

    Input ports ``plant_state`` [q; v] and ``wheel_torque_commands`` (per wheel [drive torque,
    brake capacity]), as :class:`~scooter_drake.systems.tyre.TyreSystem`. Output ports
    ``tyre_forces`` (TYRE_FORCE_FIELDS per wheel), ``axle_torques`` (per wheel, for the plant's
    actuation input), ``generalized_forces`` (size nv, for the plant's applied generalized
    force input; it replaces the Python system's ``spatial_forces``) and ``newton_converged``
    (per wheel, 1 when the step met the tolerance within ``newton_iterations`` stages; logged).
    """

    def __init__(
        self,
        *,
        tyre: MagicFormulaLongitudinal,
        wheels: tuple[WheelGeometry, ...],
        deck: DeckIndices,
        time_step: float,
        low_speed_mps: float | None = None,
        newton_iterations: int = DEFAULT_NEWTON_ITERATIONS,
        evaluate_stages: int = DEFAULT_EVALUATE_STAGES,
    ):
        super().__init__()
        if newton_iterations < 0 or evaluate_stages < 0:
            raise ValueError(
                f"newton_iterations = {newton_iterations!r}, evaluate_stages = "
                f"{evaluate_stages!r}: must be >= 0"
            )
        wheels = tuple(wheels)
        model = _Model(
            tyre, float(time_step), tyre.VXLOW if low_speed_mps is None else float(low_speed_mps)
        )
        builder = DiagramBuilder()
        stages = _Stages(builder, len(wheels))
        select = builder.AddSystem(_state_selector(deck, wheels))
        inputs = builder.AddSystem(Multiplexer([select.get_output_port().size(), 2 * len(wheels)]))
        inputs.set_name("tyre_inputs")
        builder.Connect(select.get_output_port(), inputs.get_input_port(0))
        blocks = [_Block(_DECK, per_wheel=False), _Block(("w0",)), _Block(("drive", "cap"))]
        kinematics = stages.add(
            "kinematics", inputs.get_output_port(), blocks, _kinematics(model, wheels), _KINEMATICS
        )
        names = _COEFFICIENTS + model.carried
        port = stages.add(
            "coefficients", kinematics, [_Block(_KINEMATICS)], _coefficients(model, wheels), names
        )
        held = names + ("g0",)
        port = stages.add("hold", port, [_Block(names)], _hold(model, wheels), held)
        result = _newton_chain(stages, model, wheels, port, newton_iterations, evaluate_stages)
        both = stages.mux("result_and_kinematics", [result, kinematics])
        outputs = _outputs(stages, both, deck, wheels)
        builder.ExportInput(select.get_input_port(), "plant_state")
        builder.ExportInput(inputs.get_input_port(1), "wheel_torque_commands")
        for port, name in zip(
            outputs,
            ("tyre_forces", "axle_torques", "generalized_forces", "newton_converged"),
            strict=True,
        ):
            builder.ExportOutput(port, name)
        self._monitor = _monitor(builder, outputs[3], float(time_step))
        builder.BuildInto(self)
        self.set_name("tyres")
        self.newton_iterations = newton_iterations
        self.wheel_names = tuple(wheel.name for wheel in wheels)

    def newton_failures(self, root_context) -> list[tuple[str, int, float]]:
        """(wheel, plant steps, time of the first) of each wheel whose step missed the Newton
        tolerance, from the monitor's log in ``root_context`` (then cleared)."""
        log = self._monitor.FindMutableLog(root_context)
        flags, times = log.data(), log.sample_times()
        failures = []
        for i, name in enumerate(self.wheel_names):
            failed = np.flatnonzero(flags[i] < 0.5)
            if failed.size:
                failures.append((name, int(failed.size), float(times[failed[0]])))
        log.Clear()
        return failures

    def get_plant_state_input_port(self):
        return self.GetInputPort("plant_state")

    def get_wheel_torque_commands_input_port(self):
        return self.GetInputPort("wheel_torque_commands")

    def get_tyre_forces_output_port(self):
        return self.GetOutputPort("tyre_forces")

    def get_axle_torques_output_port(self):
        return self.GetOutputPort("axle_torques")

    def get_generalized_forces_output_port(self):
        return self.GetOutputPort("generalized_forces")

    def get_newton_converged_output_port(self):
        return self.GetOutputPort("newton_converged")
