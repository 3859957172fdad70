"""Quasi-static grip step (MODEL.md 4.1): Newton with load stepping, a trust region, force control.

The four finger moment scales ``s_i`` are unknowns beside the displacements, with one equation
per finger: its total normal contact force on the handle equals ``alpha_i * lambda * f``
(Table 1 shares, lambda the load factor). Each Newton iteration solves the bordered system

    [ K    -M ] [dz]   [ -r + M s ]
    [ G B   0 ] [ds] = [ -g       ]

by one factorisation of K and five right-hand sides (Schur complement on the 4 x 4 block).
The mesh's small initial interference with the handle is there from the first load step: the
contact pressure is a face's mean (``solver.contact``), and a finger must touch for its force to
be controlled by its moments (a finger that leaves the handle during an iteration keeps its
moment, ``_BorderedFactor``). Friction history is committed after each converged step; the
augmented-Lagrangian multipliers are updated (Uzawa) after the last step until the contact
pressure settles.

Convergence of a step: ||r||_inf <= ``force_tol`` (N, on every force dof; moments in N m on
bone rotations), |g_i| <= ``grip_tol`` * alpha_i f, and ||dz||_inf <= ``disp_tol`` (m, rad)
for the simplified Newton correction dz of the accepted state (computed with the last
factorised matrix, ``GripSolver._converged``). A step that does not converge in
``max_iterations`` is cut back (halved); after ``max_cutbacks`` a ``ConvergenceError`` names
the step, iteration and residual. A first step that would carry more than
``first_step_max_force_n`` of grip force starts halved (``_load_schedule``). The iteration
count of the state (``newton_iterations`` in the result) includes the iterations of attempts
that were cut back; each load step's record counts its accepted attempt.

Each Newton correction is scaled into a trust region (``_trust_size``): no bone turns by more than
``rho * max_rotation_step_rad`` and nothing moves by more than ``rho * max_displacement_step_m``.
The radius factor ``rho`` starts at ``trust_initial_factor`` in every Newton solve and adapts to
how well the linear model predicted the step (``_adapt_radius``), between 1 and
``trust_max_factor``; there is no residual-decrease test. The tangent's symbolic factorisation is
reused across all iterations (``solver.linalg.Refactorizer``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from solver.errors import ConvergenceError
from solver.linalg import Factor, Refactorizer
from solver.system import Evaluation, HandArmSystem

ALPHA = np.array([1 / 3, 1 / 3, 2 / 9, 1 / 9])
"""Table 1 (Freund et al. 2002): share of the grip force of index, middle, ring, little."""


@dataclass(frozen=True)
class GripSettings:
    """Tolerances, load steps and the trust region of the grip Newton (docs/grip.md).

    Trust region: base caps ``max_rotation_step_rad`` and ``max_displacement_step_m`` per
    iteration, times a factor starting at ``trust_initial_factor``, multiplied or divided by
    ``trust_growth`` after each step (``GripSolver._adapt_radius``), within [1, ``trust_max_factor``].
    Measured on the coarse model, 30 N: start 1: 46 iterations, 4: 42, 8: 43, 16: 50.
    """

    force_tol_n: float = 1e-4
    grip_tol: float = 1e-3
    disp_tol_m: float = 1e-8
    max_iterations: int = 40
    max_cutbacks: int = 6
    load_steps: tuple[float, ...] = (0.25, 0.375, 0.5, 0.75, 1.0)
    first_step_max_force_n: float = 7.5
    augmentations: int = 12
    augment_tol_relative: float = 0.02
    max_rotation_step_rad: float = 0.02
    max_displacement_step_m: float = 5e-4
    trust_initial_factor: float = 4.0
    trust_growth: float = 2.0
    trust_max_factor: float = 16.0
    line_search_trials: int = 5


@dataclass
class StepRecord:
    load_factor: float
    iterations: int                        # of the accepted attempt
    residual_norm: float
    cutbacks: int


@dataclass
class GripState:
    """Converged gripped state: what the harmonic step linearises about."""

    u: NDArray[np.float64]                 # (n, 3) nodal displacements
    scales: NDArray[np.float64]            # (4,) finger moment scales, N m per unit ratio
    evaluation: Evaluation
    settings: GripSettings                 # what the state was solved to (the result reports them)
    steps: list[StepRecord]
    iterations: int                        # every Newton iteration, cut-back attempts included
    augmentation_change_relative: float    # next Uzawa update's largest change / peak pressure

    @property
    def contact(self):
        return self.evaluation.contact


@dataclass
class _BorderedFactor:
    """The factorised bordered Newton matrix [[K, -M], [G, 0]] by a Schur complement on the
    finger scales: the factor of K (n_dof, n_dof), K^-1 M (n_dof, 4), G (4, n_dof) and the Schur
    complement G K^-1 M (4, 4).

    A finger with no face in contact has a zero row of G: its force equation cannot be solved
    for its moment, so that iteration keeps its moment (``ds_i = 0``, the Schur row replaced by
    the identity) and the moment, unbalanced, turns the finger back onto the handle."""

    factor: Factor
    k_inv_m: NDArray[np.float64]
    grad: NDArray[np.float64]
    schur: NDArray[np.float64]
    touching: NDArray[np.bool_]

    @classmethod
    def of(cls, factorizer: Refactorizer, tangent, moments: NDArray, grad: NDArray) -> _BorderedFactor:
        """One factorisation of the tangent (its symbolic analysis reused across iterations by
        ``factorizer``) and four right-hand sides, the unit finger moments (n_dof, 4)."""
        factor = factorizer.factorize(tangent)
        k_inv_m = factor.solve(moments)
        touching = grad.any(axis=1)
        schur = grad @ k_inv_m
        schur[~touching] = np.eye(len(schur))[~touching]
        return cls(factor, k_inv_m, grad, schur, touching)

    def solve(self, rhs: NDArray, g: NDArray) -> tuple[NDArray, NDArray]:
        """dz (n_dof,) and ds (4,) with K dz - M ds = rhs and G dz = -g (``ds_i = 0`` for a
        finger off the handle)."""
        a = self.factor.solve(rhs)
        ds = np.linalg.solve(self.schur, np.where(self.touching, -g - self.grad @ a, 0.0))
        return a + self.k_inv_m @ ds, ds


class GripSolver:
    """Runs the grip step on a ``HandArmSystem`` for a requested total grip force."""

    def __init__(self, system: HandArmSystem, grip_force_n: float, settings: GripSettings = GripSettings(),
                 progress: Callable[[float], None] | None = None) -> None:
        self.system = system
        self.f = grip_force_n
        self.settings = settings
        self.progress = progress or (lambda fraction: None)
        self.factorizer = Refactorizer()

    def _residuals(self, ev: Evaluation, scales: NDArray, lam: float) -> tuple[NDArray, NDArray]:
        r = self.system.residual(ev, scales)
        g = ev.contact.group_normal_force_n[self.system.finger_groups] - ALPHA * lam * self.f
        return r, g

    def _balanced(self, r: NDArray, g: NDArray) -> bool:
        """Force and grip criteria: ||r||_inf <= force_tol and every |g_i| <= grip_tol alpha_i f."""
        s = self.settings
        return np.abs(r).max() <= s.force_tol_n and bool(np.all(np.abs(g) <= s.grip_tol * ALPHA * self.f))

    def _converged(self, r: NDArray, g: NDArray, bordered: _BorderedFactor | None) -> bool:
        """All three criteria at the current state; the correction criterion on the simplified
        Newton correction ``-J_old^-1 (r, g)`` of the current state, J_old the last factorised
        bordered matrix (Deuflhard 2004, ch. 2.1): how far this state is from the solution, at the
        cost of one solve instead of a further factorisation. The first state of a Newton solve
        (``bordered`` None) needs the force and grip criteria only."""
        if not self._balanced(r, g):
            return False
        if bordered is None:
            return True
        dz, _ = bordered.solve(-r, g)
        return np.abs(dz).max() <= self.settings.disp_tol_m

    def _newton(self, u: NDArray, scales: NDArray, lam: float) -> tuple[NDArray, NDArray, Evaluation, int]:
        """Newton iterations at one load factor, each step scaled into the trust region.

        Fingers settle on the handle by rolling and sliding a few degrees from the meshed
        posture until their three joint moments balance (MODEL.md 4.1), so early steps cross
        many stick/slip and contact changes; the cap keeps a step from overshooting them and
        the iterations end quadratic. Raises ConvergenceError on failure.
        """
        sys, s = self.system, self.settings
        ev = sys.evaluate(u)
        r, g = self._residuals(ev, scales, lam)
        bordered = None
        radius, taken = s.trust_initial_factor, None
        for it in range(1, s.max_iterations + 1):
            if self._converged(r, g, bordered):
                return u, scales, ev, it - 1
            try:
                grad = sys.finger_force_gradient(ev.contact).toarray()
                bordered = _BorderedFactor.of(self.factorizer, sys.tangent(ev, scales), ev.moments, grad)
                dz, ds = bordered.solve(-r, g)
                if taken is not None:
                    radius = self._adapt_radius(radius, *taken, self._trust_size(dz))
                step = min(1.0, radius / max(self._trust_size(dz), 1e-300))
                u, scales, ev, r, g, step = self._line_search(u, scales, dz, ds, lam, step)
            except ConvergenceError as exc:      # a singular tangent or no admissible step
                exc.details["iterations"] = it   # the attempt's work, which run() counts
                raise
            taken = (step, self._trust_size(dz))
        if self._balanced(r, g):
            return u, scales, ev, s.max_iterations
        raise ConvergenceError(
            f"grip Newton did not converge at load factor {lam:.3f} after {s.max_iterations} iterations: "
            f"residual {np.abs(r).max():.3e} N, finger force error {np.abs(g).max():.3e} N",
            stage="grip", load_factor=lam, iterations=s.max_iterations, residual_n=float(np.abs(r).max()))

    def _trust_size(self, dz: NDArray) -> float:
        """Size of a correction dz (n_dof,) in units of the base caps: the larger of its biggest
        bone rotation over ``max_rotation_step_rad`` and its biggest nodal or bone displacement
        over ``max_displacement_step_m`` (a step of size <= rho fits the trust region)."""
        nf = 3 * self.system.bodies.n_free
        bones = dz[nf:].reshape(-1, 6)
        biggest_rotation = np.abs(bones[:, 3:]).max(initial=0.0)
        biggest_motion = max(np.abs(dz[:nf]).max(initial=0.0), np.abs(bones[:, :3]).max(initial=0.0))
        s = self.settings
        return max(biggest_rotation / s.max_rotation_step_rad, biggest_motion / s.max_displacement_step_m)

    def _adapt_radius(self, radius: float, step: float, size: float, next_size: float) -> float:
        """New trust-region factor after a step of fraction ``step`` along a correction of size
        ``size`` (``_trust_size``), given the size ``next_size`` of the next Newton correction.

        The linear model predicts the next correction to be ``(1 - step) size``. If it shrank by
        at least half the predicted amount (``next_size <= (1 - step/2) size``) the model held
        and the radius grows by ``trust_growth`` (at most ``trust_max_factor``); if it grew
        (``next_size > size``: a contact or stick/slip change the model did not see) the radius
        shrinks by the same factor, never below 1 (the base caps); otherwise it stays. A test on
        the Newton corrections, not on the residual norm, which rises for a few iterations while
        the fingers roll onto the handle (see ``_line_search``).
        """
        s = self.settings
        if next_size <= (1.0 - 0.5 * step) * size:
            return min(radius * s.trust_growth, s.trust_max_factor)
        if next_size > size:
            return max(radius / s.trust_growth, 1.0)
        return radius

    def _line_search(self, u, scales, dz, ds, lam, step):
        """Take the fraction ``step`` of the Newton correction (the trust-region cap), halving it
        only if it would invert an element; returns the new state and the fraction taken.

        No residual-decrease test: on the way to the gripped posture the residual norm rises for
        a few iterations while fingers roll onto the handle and contact points switch between
        stick and slip, and a backtracking search then creeps along in 1/64 steps (measured:
        40 iterations against 8 with the cap alone on the same moment-controlled step).
        """
        sys = self.system
        state = sys.bodies.state()
        for _ in range(self.settings.line_search_trials):
            u_try = sys.bodies.expand(step * dz, u)
            try:
                ev = sys.evaluate(u_try)
            except ConvergenceError as exc:
                if exc.stage != "assembly":          # not an inverted tetrahedron
                    raise
                sys.bodies.restore(state)
                step *= 0.5
                continue
            s_try = scales + step * ds
            r, g = self._residuals(ev, s_try, lam)
            return u_try, s_try, ev, r, g, step
        raise ConvergenceError(f"grip step inverts elements at every trial length at load factor {lam:.3f}",
                               stage="grip", load_factor=lam)

    def run(self) -> GripState:
        """Load steps with cut-back, then augmented-Lagrangian updates at full load until the
        next would change no multiplier by more than ``augment_tol_relative`` of the peak
        pressure, at most ``augmentations``; the state records where that ended."""
        sys, s = self.system, self.settings
        u = np.zeros((sys.n_nodes, 3))
        scales = np.zeros(4)
        steps: list[StepRecord] = []
        total = 0
        lam_done = 0.0
        targets = self._load_schedule()
        cutbacks = 0
        ev = None
        while targets:
            lam = targets[0]
            state = sys.bodies.state()
            try:
                u_new, scales_new, ev, its = self._newton(u, scales, lam)
            except ConvergenceError as exc:
                sys.bodies.restore(state)
                total += int(exc.details.get("iterations", 0))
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
            if self._next_change(ev) <= s.augment_tol_relative:
                break
            sys.contact.augment(ev.contact)
            u, scales, ev, its = self._newton(u, scales, 1.0)
            sys.contact.commit(ev.contact)
            total += its
            steps.append(StepRecord(1.0, its, float(np.abs(sys.residual(ev, scales)).max()), 0))
            self.progress(0.8 + 0.2 * (k + 1) / s.augmentations)
        return GripState(u, scales, ev, s, steps, total, self._next_change(ev))

    def _load_schedule(self) -> list[float]:
        """``load_steps`` with the first step halved until it carries at most
        ``first_step_max_force_n`` of grip force: the steps a cut-back of the first step would
        take, without the failed attempts. The first step closes the meshed interference and
        rolls the fingers onto the handle. On the default mesh (2026-12-20) first steps of 1.25 to
        7.5 N converged in 11 to 19 iterations (every set at 5 to 20 N but ``wu2017`` at 20 N, and
        ``havsim2026_pressure`` v3 at 30 N); 10 N (40 N's first quarter) took 32 with
        ``havsim2026`` and failed after 40 with v3, ``wang2022`` and ``wu2017``, which were then cut
        back to 5 N (``wu2017`` on to 2.5 N; docs/grip.md)."""
        steps = list(self.settings.load_steps)
        while steps[0] * self.f > self.settings.first_step_max_force_n:
            steps.insert(0, 0.5 * steps[0])
        return steps

    def _next_change(self, ev: Evaluation) -> float:
        """Largest change the next Uzawa update would make to a face pressure, over the peak."""
        return self.system.contact.multiplier_change(ev.contact) / float(ev.contact.group_max_pressure_pa.max())
