"""Quasi-static grip step (MODEL.md 4.1): Newton with load stepping, line search, force control.

The four finger moment scales ``s_i`` are unknowns beside the displacements, with one equation
per finger: its total normal contact force on the handle equals ``alpha_i * lambda * f``
(Table 1 shares, lambda the load factor). Each Newton iteration solves the bordered system

    [ K    -M ] [dz]   [ -r + M s ]
    [ G B   0 ] [ds] = [ -g       ]

by one factorisation of K and five right-hand sides (Schur complement on the 4 x 4 block).
The initial interference of the mesh is ramped in through the contact offset over the first
load steps (NUMERICS.md). Friction history is committed after each converged step; the
augmented-Lagrangian multipliers are updated (Uzawa) after the last step until the contact
pressure settles.

Convergence of a step: ||r||_inf <= ``force_tol`` (N, on every force dof; moments in N m on
bone rotations), |g_i| <= ``grip_tol`` * alpha_i f, and ||dz||_inf <= ``disp_tol`` (m).
A step that does not converge in ``max_iterations`` is cut back (halved); after
``max_cutbacks`` a ``ConvergenceError`` names the step, iteration and residual.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from solver.errors import ConvergenceError
from solver.linalg import factorize
from solver.system import Evaluation, HandArmSystem

ALPHA = np.array([1 / 3, 1 / 3, 2 / 9, 1 / 9])
"""Table 1 (Freund et al. 2002): share of the grip force of index, middle, ring, little."""


@dataclass(frozen=True)
class GripSettings:
    force_tol_n: float = 1e-4
    grip_tol: float = 1e-3
    disp_tol_m: float = 1e-8
    max_iterations: int = 40
    max_cutbacks: int = 6
    load_steps: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
    interference_ramp_until: float = 1.0
    augmentations: int = 4
    augment_tol_relative: float = 0.05
    max_rotation_step_rad: float = 0.02
    max_displacement_step_m: float = 5e-4
    line_search_trials: int = 5


@dataclass
class StepRecord:
    load_factor: float
    iterations: int
    residual_norm: float
    cutbacks: int


@dataclass
class GripState:
    """Converged gripped state: what the harmonic step linearises about."""

    u: NDArray[np.float64]                 # (n, 3) nodal displacements
    scales: NDArray[np.float64]            # (4,) finger moment scales, N m per unit ratio
    evaluation: Evaluation
    steps: list[StepRecord] = field(default_factory=list)
    iterations: int = 0

    @property
    def contact(self):
        return self.evaluation.contact


def _solve_bordered(tangent, moments: NDArray, g: NDArray, grad: NDArray,
                    rhs: NDArray) -> tuple[NDArray, NDArray]:
    """Solve the bordered Newton system by a Schur complement on the finger scales."""
    sol = factorize(tangent).solve(np.column_stack([rhs, moments]))
    a, b = sol[:, 0], sol[:, 1:]
    schur = grad @ b
    ds = np.linalg.solve(schur, -g - grad @ a)
    return a + b @ ds, ds


class GripSolver:
    """Runs the grip step on a ``HandArmSystem`` for a requested total grip force."""

    def __init__(self, system: HandArmSystem, grip_force_n: float, settings: GripSettings = GripSettings(),
                 progress: Callable[[float], None] | None = None) -> None:
        self.system = system
        self.f = grip_force_n
        self.settings = settings
        self.progress = progress or (lambda fraction: None)

    def offset(self, lam: float) -> float:
        ramp = self.settings.interference_ramp_until
        return self.system.mesh.interference_m * max(0.0, 1.0 - lam / ramp)

    def _residuals(self, ev: Evaluation, scales: NDArray, lam: float) -> tuple[NDArray, NDArray]:
        r = self.system.residual(ev, scales)
        g = ev.contact.group_normal_force_n[self.system.finger_groups] - ALPHA * lam * self.f
        return r, g

    def _converged(self, r: NDArray, g: NDArray, dz: NDArray | None) -> bool:
        s = self.settings
        return (np.abs(r).max() <= s.force_tol_n and np.all(np.abs(g) <= s.grip_tol * ALPHA * self.f)
                and (dz is None or np.abs(dz).max() <= s.disp_tol_m))

    def _newton(self, u: NDArray, scales: NDArray, lam: float) -> tuple[NDArray, NDArray, Evaluation, int]:
        """Newton iterations at one load factor with a capped, backtracking line search.

        Fingers settle on the handle by rolling and sliding a few degrees from the meshed
        posture until their three joint moments balance (MODEL.md 4.1), so early steps cross
        many stick/slip and contact changes; the cap keeps a step from overshooting them and
        the iterations end quadratic. Raises ConvergenceError on failure.
        """
        sys, s = self.system, self.settings
        offset = self.offset(lam)
        ev = sys.evaluate(u, offset)
        r, g = self._residuals(ev, scales, lam)
        dz = None
        for it in range(1, s.max_iterations + 1):
            if self._converged(r, g, dz):
                return u, scales, ev, it - 1
            grad = sys.finger_force_gradient(ev.contact).toarray()
            dz, ds = _solve_bordered(sys.tangent(ev, scales), ev.moments, g, grad, -r)
            u, scales, ev, r, g = self._line_search(u, scales, dz, ds, lam, offset)
        if self._converged(r, g, None):
            return u, scales, ev, s.max_iterations
        raise ConvergenceError(
            f"grip Newton did not converge at load factor {lam:.3f} after {s.max_iterations} iterations: "
            f"residual {np.abs(r).max():.3e} N, finger force error {np.abs(g).max():.3e} N",
            stage="grip", load_factor=lam, iterations=s.max_iterations, residual_n=float(np.abs(r).max()))

    def _step_cap(self, dz: NDArray) -> float:
        """Largest step fraction that keeps every bone rotation and nodal displacement increment
        within the settings' caps (a trust region against overshooting a contact change)."""
        nf = 3 * self.system.bodies.n_free
        bones = dz[nf:].reshape(-1, 6)
        biggest_rotation = np.abs(bones[:, 3:]).max(initial=0.0)
        biggest_motion = max(np.abs(dz[:nf]).max(initial=0.0), np.abs(bones[:, :3]).max(initial=0.0))
        s = self.settings
        return min(1.0, s.max_rotation_step_rad / max(biggest_rotation, 1e-300),
                   s.max_displacement_step_m / max(biggest_motion, 1e-300))

    def _line_search(self, u, scales, dz, ds, lam, offset):
        """Take the Newton step scaled down to the trust-region cap (``_step_cap``), halving it
        only if it would invert an element.

        No residual-decrease test: on the way to the gripped posture the residual norm rises for
        a few iterations while fingers roll onto the handle and contact points switch between
        stick and slip, and a backtracking search then creeps along in 1/64 steps (measured:
        40 iterations against 8 with the cap alone on the same moment-controlled step).
        """
        sys = self.system
        state = sys.bodies.state()
        step = self._step_cap(dz)
        for _ in range(self.settings.line_search_trials):
            u_try = sys.bodies.expand(step * dz, u)
            if sys.solid.min_jacobian(u_try) > 0.0:
                ev = sys.evaluate(u_try, offset)
                s_try = scales + step * ds
                r, g = self._residuals(ev, s_try, lam)
                return u_try, s_try, ev, r, g
            sys.bodies.restore(state)
            step *= 0.5
        raise ConvergenceError(f"grip step inverts elements at every trial length at load factor {lam:.3f}",
                               stage="grip", load_factor=lam)

    def run(self) -> GripState:
        """Load steps with cut-back, then augmented-Lagrangian updates at full load."""
        sys, s = self.system, self.settings
        u = np.zeros((sys.n_nodes, 3))
        scales = np.zeros(4)
        steps: list[StepRecord] = []
        total = 0
        lam_done = 0.0
        targets = list(s.load_steps)
        cutbacks = 0
        ev = None
        while targets:
            lam = targets[0]
            state = sys.bodies.state()
            try:
                u_new, scales_new, ev, its = self._newton(u, scales, lam)
            except ConvergenceError:
                sys.bodies.restore(state)
                cutbacks += 1
                if cutbacks > s.max_cutbacks:
                    raise
                targets.insert(0, 0.5 * (lam_done + lam))
                continue
            u, scales, lam_done = u_new, scales_new, targets.pop(0)
            sys.contact.commit(ev.contact)
            total += its
            steps.append(StepRecord(lam, its, float(np.abs(sys.residual(ev, scales)).max()), cutbacks))
            cutbacks = 0
            self.progress(lam_done * 0.8)
        for k in range(s.augmentations):
            peak = float(ev.contact.group_max_pressure_pa.max())
            change = sys.contact.augment(ev.contact)
            if change <= s.augment_tol_relative * peak:
                break
            u, scales, ev, its = self._newton(u, scales, 1.0)
            sys.contact.commit(ev.contact)
            total += its
            steps.append(StepRecord(1.0, its, float(np.abs(sys.residual(ev, scales)).max()), 0))
            self.progress(0.8 + 0.2 * (k + 1) / s.augmentations)
        return GripState(u, scales, ev, steps, total)
