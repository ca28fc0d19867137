"""MeshDMP: a rhythmic DMP whose state lives on a triangle mesh (paper §III-C/D).

Transformation and canonical systems (eq. 13 with DESIGN-NOTES §1)::

    Nabla_z z = Omega * ( alpha * (beta * Log_y(g) - z) + forcing(y, z, phi) )
    y_dot     = Omega * z
    phi_dot   = Omega,               Omega = 2 pi / period

with the forcing ``r * T * f(phi)``, ``f(phi) = sum_i Psi_i w_i / sum_i Psi_i``,
``Psi_i = exp(h (cos(phi - c_i) - 1))`` (eq. 14) and ``w_i`` in R^2: the forcing is
a 2-D vector expressed in a local frame ``T``:

``frame="centre"`` (default)
    a frame ``E = [e1, e2]`` fixed in the tangent plane at the centre ``g`` and
    carried to ``y`` by parallel transport along the geodesic, ``T = P_{g->y} E``.
    The forcing then depends on the phase and the position only; on a flat mesh
    it is exactly a Euclidean rhythmic DMP.  ``e1`` points from the centre towards
    the start (the *reference* sample of the demonstration), so a start elsewhere
    around the centre rotates the pattern with it.
``frame="velocity"``
    the paper's ``T(y, z) = [z/|z|, n x z/|z|]``.  Measured less stable (see
    docs/skills.md and DESIGN-NOTES §4): kept for comparison.

Conventions the paper leaves open (DESIGN-NOTES §5-7), as implemented here:

* **amplitude** ``r = ||Log_{y0}(g)||``.  The skill stores its *reference
  radius*: the distance from the centre of the reference sample, which is the
  demonstration's first sample unless that lies within 25 % of the largest
  centre distance (a figure-8 starting at its crossing point, ``r = 0``); then
  the sample farthest from the centre is the reference and a rollout from a given
  ``start`` begins at that sample's phase.  The rollout's scale is
  ``||Log_{start}(g)|| / reference radius`` (1 on the demonstration itself).
* **initial velocity** (paper: "the algorithm determines the proper initial
  velocity"): the demonstration's velocity at the starting phase, expressed in
  the centre frame and scaled like the pattern, transported to the start: the
  orbit's own on a flat neighbourhood.  On a curved one (with a ``start`` and a
  fixed centre) it is not (up to ~13 % off on the bunny, a first-cycle
  transient of ~1.5e-2 of the pattern), so the rollout reads the velocity and
  the phase from a warm-up run's settled orbit at the point nearest the start,
  and scales the amplitude (by ~1e-3) so the orbit passes through the start
  (:func:`settled_state`, ``settle=True``).  Either way the rollout
  starts on the orbit instead of converging to it.
* **integration**: semi-implicit Euler on the manifold: ``z`` is updated in the
  tangent plane at ``y``, ``y`` steps with the exponential map (straightest walk),
  and ``z`` is carried to the new point by the walk's own parallel transport.
* **boundary**: a step that reaches the mesh boundary stops on it and keeps only
  the velocity component along the boundary (or inwards); the next step leaves
  along the edge or inwards, never out, so the path slides along a hole's rim
  instead of sticking to it.  Such samples are flagged in ``hit_boundary``.

The mathematics is in free functions, in one module per part of the skill (all re-exported
here, so ``from meshdmp.dmp import learn_forcing`` keeps working); :class:`MeshDMP` is a thin
class holding a fitted skill's values and calling them:

=================================  ========================================================
canonical system (eq. 12)          :mod:`meshdmp.forcing_term`: :func:`angular_frequency`,
                                   :func:`canonical_phase`
forcing term (eq. 14)              :mod:`meshdmp.forcing_term`: :func:`basis_centres`,
                                   :func:`basis`, :func:`forcing`, :func:`tangent_frame`
learning (eqs. 15-18)              :mod:`meshdmp.learning`: :func:`learn_forcing` =
                                   :func:`samples_on_mesh` (closest points, tangent
                                   velocities, covariant accelerations),
                                   :func:`logs_to_centre`, :func:`reference_sample`,
                                   :func:`target_forcing` (eq. 17, world frame),
                                   :func:`local_forcing`, :func:`fit_weights` (least squares)
transformation system (eq. 13)     :mod:`meshdmp.rollout`: :func:`transformation_step` (one
                                   step), :func:`centre_frame_forcing`
rollout                            :mod:`meshdmp.rollout`: :func:`initial_state`,
                                   :func:`settled_state`, :func:`integrate_reference`
                                   (readable loop), :func:`integrate_compiled` (the same
                                   steps, compiled); the constants in a :class:`SkillDynamics`
the skill and its file             this module: :class:`MeshDMP`, ``SKILL_FORMAT``
=================================  ========================================================
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .demonstration import FitReport, prepare_demonstration
from .errors import SkillError
from .forcing_term import angular_frequency, basis, basis_centres, canonical_phase, forcing, tangent_frame
from .learning import (
    LearnedForcing,
    MeshSamples,
    fit_weights,
    learn_forcing,
    local_forcing,
    logs_to_centre,
    reference_sample,
    reproduction_rmse,
    samples_on_mesh,
    target_forcing,
)
from .mesh import Mesh
from .moving import CentreTrack, into_face
from .rollout import (
    SETTLE_MAX_CYCLES,
    SETTLE_MIN_BUDGET,
    SETTLE_TIME_CONSTANTS,
    SETTLE_WINDOW,
    DMPState,
    SkillDynamics,
    Trajectory,
    centre_frame_forcing,
    flat_around,
    initial_state,
    integrate_compiled,
    integrate_reference,
    settled_state,
    transformation_step,
)

__all__ = [
    "SETTLE_MAX_CYCLES",
    "SETTLE_MIN_BUDGET",
    "SETTLE_TIME_CONSTANTS",
    "SETTLE_WINDOW",
    "SKILL_FORMAT",
    "SKILL_VERSION",
    "SKILL_VERSIONS_READ",
    "DMPState",
    "LearnedForcing",
    "MeshDMP",
    "MeshSamples",
    "SkillDynamics",
    "Trajectory",
    "angular_frequency",
    "basis",
    "basis_centres",
    "canonical_phase",
    "centre_frame_forcing",
    "fit_weights",
    "flat_around",
    "forcing",
    "initial_state",
    "integrate_compiled",
    "integrate_reference",
    "learn_forcing",
    "local_forcing",
    "logs_to_centre",
    "reference_sample",
    "reproduction_rmse",
    "samples_on_mesh",
    "settled_state",
    "tangent_frame",
    "target_forcing",
    "transformation_step",
]

SKILL_FORMAT = "meshdmp.skill"
SKILL_VERSION = 2
#: skill file versions this meshdmp reads (1: before the fit record; 2: with ``"fit"``)
SKILL_VERSIONS_READ = (1, 2)


class MeshDMP:
    """A rhythmic skill on meshes: learn it on one surface, run it on any.

    A thin class over this module's functions: :meth:`fit` holds what
    :func:`learn_forcing` returns, :meth:`rollout` runs :func:`initial_state`,
    :func:`settled_state` and :func:`integrate_compiled` (or
    :func:`integrate_reference`) with :attr:`dynamics`.

    Parameters
    ----------
    n_basis : int
        Number ``N`` of periodic Gaussian basis functions.
    alpha, beta : float
        Gains of the transformation system (``beta`` defaults to ``alpha / 4``).
    frame : {"centre", "velocity"}
        Local frame of the forcing term (module docstring).
    width : float, optional
        Basis width ``h`` (default ``N``; DESIGN-NOTES §6).
    """

    def __init__(
        self,
        n_basis: int = 20,
        alpha: float = 22.0,
        beta: float | None = None,
        frame: str = "centre",
        width: float | None = None,
    ) -> None:
        if int(n_basis) < 2:
            raise SkillError(f"n_basis must be at least 2, got {n_basis}")
        if not (np.isfinite(alpha) and alpha > 0):
            raise SkillError(f"alpha must be a positive number, got {alpha}")
        if frame not in ("centre", "velocity"):
            raise SkillError(f"frame must be 'centre' or 'velocity', got {frame!r}")
        self.n_basis = int(n_basis)
        self.alpha = float(alpha)
        self.beta = float(alpha) / 4.0 if beta is None else float(beta)
        self.frame = frame
        self.width = float(self.n_basis if width is None else width)
        self.centres_phase = basis_centres(self.n_basis)
        self.weights_: np.ndarray | None = None
        self.fit_report_: FitReport | None = None

    # ------------------------------------------------------------- learning
    def _check_fitted(self) -> np.ndarray:
        """The weights, or a :class:`SkillError` when the skill has not been fitted."""
        if self.weights_ is None:
            raise SkillError("this MeshDMP has not been fitted: call fit() or MeshDMP.load()")
        return self.weights_

    @property
    def dynamics(self) -> SkillDynamics:
        """The fitted transformation system's constants (:class:`SkillDynamics`)."""
        W = self._check_fitted()
        return SkillDynamics(self.alpha, self.beta, W, self.centres_phase, self.width, self.frame,
                             self.reference_radius_)

    def fit(self, mesh: Mesh, t, positions, centre=None, period: float | None = None) -> "MeshDMP":
        """Learn the forcing term from a recording of one or several cycles (eqs. 15-18).

        The recording is analysed by :func:`meshdmp.demonstration.prepare_demonstration`
        (uneven timestamps resampled to the median step, gaps reported, the period found and
        refined over whole cycles, noise smoothed, a hovering tool projected); what it found
        is ``self.fit_report_``.  Then: the samples are projected onto the mesh (closest
        point), their velocities onto the tangent planes preserving their norm, the covariant
        acceleration by transporting the neighbours' velocities (eq. 18, centred), and the
        weights of every used sample of every cycle by one least-squares fit, each sample with
        its own ``Omega = dphi/dt`` (:func:`learn_forcing`, whose steps are the free functions of
        this module); then one period is rolled out to measure ``rmse_``.

        Parameters
        ----------
        mesh : Mesh
        t : array, shape (n,)
            Sample times (s), strictly increasing.  One period of uniform samples (the period
            is then ``n * dt``) fits exactly as it always did.
        positions : array, shape (n, 3)
            Cartesian samples, on the part or within ``mesh.offset_tolerance`` of it.
        centre : point or SurfacePoint, optional
            The centre ``g``; default the projection of the used samples' mean.
        period : float, optional
            The cycle period (s), if known; default: estimated from the recording.
        """
        demo = prepare_demonstration(mesh, t, positions, period=period)
        used = demo.positions[demo.used]
        # the rollout moves a centre off a curved vertex/edge (moving.into_face): so does the fit
        g = into_face(mesh, mesh.surface_point(used.mean(axis=0) if centre is None else centre))
        learned = learn_forcing(mesh, demo, g, self.alpha, self.beta, self.frame, self.centres_phase, self.width)
        self.weights_ = learned.weights
        self.period_ = float(demo.report.period)
        self.dt_ = demo.step
        self.centre_ = g.position.copy()
        self.start_ = learned.samples.positions[0].copy()
        self.axis_ = learned.axis
        self.reference_radius_ = learned.reference_radius
        self.reference_phase_ = learned.reference_phase
        self.extent_ = learned.extent
        self.initial_velocity_ = learned.initial_velocity
        self.start_velocity_ = learned.start_velocity
        self.fit_mesh_ = mesh.name
        self.fit_report_ = demo.report
        self.forcing_rmse_ = learned.forcing_rmse
        # reproduction: one period rolled out from the start, against every used sample at its phase
        roll = self.rollout(mesh, centre=g, duration=self.period_ - 0.5 * self.dt_, dt=self.dt_)
        self.rmse_ = reproduction_rmse(roll, learned.samples)
        self.demo_positions_ = learned.samples.positions
        return self

    # ------------------------------------------------------------- execution
    def forcing(self, phi) -> np.ndarray:
        """The learned local forcing ``f(phi)`` (2-D, per unit radius), shape (n, 2)."""
        return forcing(phi, self._check_fitted(), self.centres_phase, self.width)

    def rollout(
        self,
        mesh: Mesh,
        start=None,
        centre=None,
        duration: float | None = None,
        dt: float = 0.001,
        period: float | None = None,
        scale: float | None = None,
        fast: bool = True,
        settle: bool = True,
    ) -> Trajectory:
        """Integrate the MeshDMP on ``mesh``.

        Parameters
        ----------
        start : point or SurfacePoint, optional
            Initial position ``y0``; default the demonstration's first sample.
        centre : point, SurfacePoint or callable ``t -> point``, optional
            The centre ``g`` (default the learned one), or a moving centre; a
            callable that maps an array of times (n,) to (n, 3) is called once.
        duration : float, optional
            Seconds to integrate (default one period).
        dt : float
            Integration step (s).
        period : float, optional
            Cycle period (default the demonstration's).
        scale : float, optional
            Override the amplitude scale (default ``||Log_{y0}(g)|| / reference radius``).
        fast : bool
            Use the compiled integrator (default); ``False`` runs the readable
            reference loop, which computes the same steps.
        settle : bool
            With a ``start`` and a fixed centre on a curved neighbourhood, begin
            on the settled orbit (:func:`settled_state`: the initial velocity
            and phase are read from a warm-up run, which costs about one period
            of integration, and the amplitude is adjusted by ~1e-3 so that the
            orbit passes through the start unless ``scale`` is given) instead of
            with the demonstration's velocity, which is the orbit's only where
            the surface is flat.  ``False`` keeps the demonstration's velocity
            (and its transient of up to ~1.5e-2 of the pattern in the first
            cycle, measured on the bunny).
        """
        dyn = self.dynamics
        period = self.period_ if period is None else float(period)
        if not (np.isfinite(period) and period > 0):
            raise SkillError(f"period must be a positive number of seconds, got {period}")
        duration = period if duration is None else float(duration)
        if not (np.isfinite(dt) and dt > 0):
            raise SkillError(f"dt must be a positive number of seconds, got {dt}")
        if not (np.isfinite(duration) and duration > 0):
            raise SkillError(f"duration must be a positive number of seconds, got {duration}")
        if scale is not None and not (np.isfinite(scale) and scale > 0):
            raise SkillError(f"scale must be a positive number, got {scale}")
        n_steps = int(np.floor(duration / dt + 1e-9)) + 1
        if n_steps > 20_000_000:
            raise SkillError(f"{n_steps} steps requested: more than the 20 million a rollout may take")
        track = CentreTrack.create(mesh, self, centre, n_steps, dt, start=start, scale=scale)
        init = initial_state(
            mesh, track, start, scale, demo_start=self.start_, start_velocity=self.start_velocity_,
            reference_phase=self.reference_phase_, initial_velocity=self.initial_velocity_, axis=self.axis_,
            reference_radius=self.reference_radius_,
        )
        integrate = integrate_compiled if fast else integrate_reference
        if settle and start is not None and track.anchor_of_step is None and not flat_around(mesh, track):
            budget = max(2 * n_steps, SETTLE_MIN_BUDGET)
            init = settled_state(integrate, mesh, track, init, dt, period, dyn, budget, rescale=scale is None)
        return integrate(mesh, track, init, n_steps, dt, period, dyn)

    # ------------------------------------------------------------- storage
    def to_dict(self) -> dict:
        """A JSON-able, versioned description holding every convention needed to run it."""
        W = self._check_fitted()
        return {
            "format": SKILL_FORMAT,
            "version": SKILL_VERSION,
            "n_basis": self.n_basis,
            "alpha": self.alpha,
            "beta": self.beta,
            "frame": self.frame,
            "basis_width": self.width,
            "basis_centres": self.centres_phase.tolist(),
            "canonical_system": "phi_dot = Omega = 2 pi / period",
            "period": self.period_,
            "dt": self.dt_,
            "weights": W.tolist(),
            "reference_radius": self.reference_radius_,
            "reference_phase": self.reference_phase_,
            "extent": self.extent_,
            "initial_velocity": self.initial_velocity_.tolist(),
            "start_velocity": self.start_velocity_.tolist(),
            "centre": self.centre_.tolist(),
            "start": self.start_.tolist(),
            "axis": self.axis_.tolist(),
            "fit_mesh": self.fit_mesh_,
            "rmse": self.rmse_,
            "fit": None if self.fit_report_ is None else self.fit_report_.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "MeshDMP":
        """Rebuild a skill from :meth:`to_dict` output; refuses unknown formats/versions."""
        if not isinstance(d, dict) or d.get("format") != SKILL_FORMAT:
            raise SkillError(f"not a MeshDMP skill (expected format {SKILL_FORMAT!r})")
        if d.get("version") not in SKILL_VERSIONS_READ:
            raise SkillError(
                f"skill version {d.get('version')!r} is not supported by this meshdmp (it reads versions "
                f"{', '.join(map(str, SKILL_VERSIONS_READ))}); upgrade meshdmp or re-fit the skill"
            )
        try:
            s = cls(int(d["n_basis"]), float(d["alpha"]), float(d["beta"]), str(d["frame"]), float(d["basis_width"]))
            s.centres_phase = np.asarray(d["basis_centres"], dtype=float)
            s.weights_ = np.asarray(d["weights"], dtype=float).reshape(s.n_basis, 2)
            s.period_ = float(d["period"])
            s.dt_ = float(d["dt"])
            s.reference_radius_ = float(d["reference_radius"])
            s.reference_phase_ = float(d["reference_phase"])
            s.extent_ = float(d["extent"])
            s.initial_velocity_ = np.asarray(d["initial_velocity"], dtype=float).reshape(2)
            s.start_velocity_ = np.asarray(d["start_velocity"], dtype=float).reshape(2)
            s.centre_ = np.asarray(d["centre"], dtype=float).reshape(3)
            s.start_ = np.asarray(d["start"], dtype=float).reshape(3)
            s.axis_ = np.asarray(d["axis"], dtype=float).reshape(3)
            s.fit_mesh_ = str(d.get("fit_mesh", ""))
            s.rmse_ = float(d.get("rmse", np.nan))
            s.fit_report_ = None if d.get("fit") is None else FitReport.from_dict(d["fit"])
        except (KeyError, TypeError, ValueError) as exc:
            raise SkillError(f"malformed skill: {exc!r}") from None
        if len(s.centres_phase) != s.n_basis or not np.isfinite(s.weights_).all():
            raise SkillError("malformed skill: basis centres/weights do not match n_basis or are not finite")
        return s

    def save(self, path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path) -> "MeshDMP":
        try:
            d = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise SkillError(f"cannot read skill file {path}: {exc}") from None
        return cls.from_dict(d)
