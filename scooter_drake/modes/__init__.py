"""Linearised modes of the scooter and rider about steady cruise, and the a_x spectrum.

Drake's ``Linearize`` cannot reach through the Python LeafSystems of the diagram (the tyres, the
rider's static term) with AutoDiff, so the linearisation here is a finite-difference Jacobian of
the discrete step map of the whole diagram,

    x_{k+1} = f(x_k),   x = [q; v] of the plant (the only discrete state of the diagram),

taken by stepping a :class:`~pydrake.systems.analysis.Simulator` by one plant time step from
perturbed plant states (central differences, every other system evaluated as in a simulation:
tyres, powertrain, driver, joint controller, SAP with contact and constraints).

Coordinates. Perturbations live in the tangent space ``[dtheta; dv]`` (size 2 nv): positions are
perturbed through ``q + N(q) dtheta`` (``MapVelocityToQDot``, so the trunk's quaternion stays on
its unit sphere to first order) and the result is mapped back with ``MapQDotToVelocity``.

Neutral and cyclic coordinates. Nothing in the model depends on where the scooter is along the
road, nor on the wheel rotation angles (the tyre force acts below the hub whatever the angle), so
the position directions "everything translates along x" (deck x and, with the anatomical rider,
the trunk's world x together) and "a wheel turns" are mapped exactly onto themselves: eigenvalue
z = 1. They are *removed* (quotient of the map by that invariant subspace) instead of being
carried as numerically noisy zero eigenvalues. Their velocities (forward speed, wheel spin rates)
are kept: the tyres and the powertrain act on them.

Hand loops. Each hand is held on the handlebar by two ball constraints (12 equations, rank 10).
A perturbation that violates them is not a motion of the rider: SAP's near-rigid regularisation
answers it with a constraint impulse that removes the violation within about a step, i.e. a very
fast, non-physical mode, and the impulse is large and nonlinear in the perturbation. So the
perturbations are taken *inside* the constraint-respecting subspace, position and velocity
directions in the null space of the constraint Jacobian J_c (``J_c dtheta = 0``,
``J_c dv = 0``), and the step map is restricted to it. That subspace is invariant to first order
(the dynamics keep satisfied constraints satisfied); :attr:`Linearization.constraint_leak`
reports how much of a step's response leaves it (relative; 8e-5 at the anatomical cruise).
Foot-deck contact is compliant point contact and stays in the model as it is (no constraint).

Eigenvalues. Discrete eigenvalues z of the reduced map become continuous ones
``s = ln(z) / dt``; frequency ``f = |Im s| / 2 pi``, damping ratio ``zeta = -Re s / |s|``.
Participation: kinetic-energy share of each generalized velocity in the mode,
``M_ii |phi_i|^2 / sum_j M_jj |phi_j|^2`` with ``phi`` the velocity part of the eigenvector
(left and right joints of the rider summed); the in-plane share is the share of the bodies'
kinetic energy in x, z translation and pitch rotation; the rider share is the kinetic energy
of the rider's motion relative to the deck over that plus the scooter's; the sway ratio is the part
of the rider's relative kinetic energy carried by its centre of mass moving fore-aft on the deck.
The rider's fore-aft sway mode is the oscillation of the rider on the scooter (rider share
>= 0.5, damping ratio < 0.5) with the largest sway ratio. The lumped rider is welded to the deck
and has none: its fore-aft swing is the deck pitch mode, which carries it rigidly.

Public API (re-exported here from the submodules):
:mod:`~scooter_drake.modes.linearization` (the step map and its reduction):
:class:`Linearization`, :func:`linearize_step`, :func:`cruise_linearization`;
:mod:`~scooter_drake.modes.modal` (eigenvalues to modes): :func:`discrete_to_continuous`,
:func:`modal_parameters`, :func:`modes_table`, :func:`cruise_modes`, :func:`sway_mode`;
:mod:`~scooter_drake.modes.spectrum` (the measured or simulated side):
:func:`dominant_frequency`, :func:`braking_ax_frequency`.
"""

from scooter_drake.modes.linearization import Linearization, cruise_linearization, linearize_step
from scooter_drake.modes.modal import (
    MODE_COLUMNS,
    cruise_modes,
    discrete_to_continuous,
    modal_parameters,
    modes_table,
    sway_mode,
)
from scooter_drake.modes.spectrum import braking_ax_frequency, dominant_frequency

__all__ = [
    "MODE_COLUMNS",
    "Linearization",
    "linearize_step",
    "discrete_to_continuous",
    "modal_parameters",
    "modes_table",
    "cruise_linearization",
    "cruise_modes",
    "sway_mode",
    "dominant_frequency",
    "braking_ax_frequency",
]
