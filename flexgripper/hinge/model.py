"""A hinge as the rest of the package sees it: compliance, segments, mass and stress.

``hinge_model(profile, width, material, method, plane)`` returns an immutable
:class:`HingeModel`. Methods:

``default``
    A 2-D finite-element solution of the actual profile on a fast graded mesh
    (``fem.FAST_MESH``): within a few tenths of a percent of the converged FEM on every entry
    (measured by ``benchmarks/hinge_methods.py``, bounded in the tests), tens of
    milliseconds per hinge shape, cached on disk and in memory by dimensionless shape. The
    segments take their share of its strain energy; the stress is its surface stress, with
    the notch's stress concentration included.
``fem``
    The reference: a refinement sequence (``fem.REFERENCE_LAYERS``) extrapolated with
    Richardson's method; its history shows the convergence.
``integrated``
    Timoshenko beam integrals of the profile (axial, bending, shear), any profile.
``closed_form``
    The same integrals in closed form (Lobontiu 2003) for the standard profiles.

The beam models ignore what a 2-D body does where its thickness changes quickly (stress
does not spread into the full flank), so they are too stiff: by 1-20 % for common notch
hinges (see the paper's Table 1 and ``flexgripper hinge --compare``). The default does not.

Plane stress is the default plane model: linear theory of a bar in bending gives E I for
any width-to-thickness ratio (the anticlastic curvature is free), the paper's and
Lobontiu's models use E, and it is the more compliant (conservative for stroke) choice.
``plane="strain"`` (E / (1 - nu^2)) is for hinges whose out-of-plane width is held, e.g.
very wide hinges between massive blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, Problems
from ..materials import Material, effective_modulus
from ..validate import LENGTH_RANGE
from . import beam, fem
from .profiles import Profile

__all__ = ["HingeModel", "Segments", "hinge_model", "METHODS", "series_compliance",
           "segment_transfer"]

METHODS = ("default", "fem", "integrated", "closed_form")


def segment_transfer(length: float, x_end: float) -> np.ndarray:
    """T with (N, V, M) at a section x_end = T @ (Fx, Fy, Mz) applied at the free end (l, 0).

    Its transpose carries the section's displacement (ux, uy, theta) to the free end.
    """
    return np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, length - x_end, 1.0]])


def series_compliance(length: float, x_bounds, local) -> np.ndarray:
    """Compliance of segments in series (paper Fig. 1): sum_k T_k^T C_k T_k [SI].

    ``local[k]`` is segment k's compliance: its end x_bounds[k+1] relative to its start,
    under loads at its end.
    """
    total = np.zeros((3, 3))
    for xe, ck in zip(np.asarray(x_bounds)[1:], local):
        T = segment_transfer(length, xe)
        total += T.T @ ck @ T
    return total


@dataclass(frozen=True)
class Segments:
    """A hinge cut into n segments (paper Fig. 1, eqs. 3-4), in the hinge frame.

    x_bounds (n+1,) [m]; compliance (n, 3, 3): each segment's end relative to its start,
    under loads at its end [SI]; mass (n,) [kg]; centroid (n,) [m along x]; inertia (n,)
    about the centroid [kg m^2].
    """

    x_bounds: np.ndarray
    compliance: np.ndarray
    mass: np.ndarray
    centroid: np.ndarray
    inertia: np.ndarray

    @property
    def count(self) -> int:
        return int(self.mass.size)

    @property
    def stiffness(self) -> np.ndarray:
        return np.linalg.inv(self.compliance)


def _sqrtm_psd(A: np.ndarray, inverse: bool = False) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    w = np.clip(w, 1e-300, None)
    return (V * (w ** (-0.5 if inverse else 0.5))) @ V.T


@dataclass(frozen=True)
class HingeModel:
    """An immutable hinge: profile, width [m], material, plane model and compliance [SI]."""

    profile: Profile
    width: float
    material: Material
    plane: str
    method: str
    compliance: np.ndarray
    #: cumulative compliance distribution at these x [m] (None: integrate the beam model)
    dist_x: np.ndarray | None = field(default=None, repr=False)
    dist_G: np.ndarray | None = field(default=None, repr=False)
    #: surface stress samples: x [m], side (+1 top, -1 bottom), S [Pa per unit load]
    stress_x: np.ndarray = field(default=None, repr=False)
    stress_side: np.ndarray = field(default=None, repr=False)
    stress_matrix: np.ndarray = field(default=None, repr=False)
    stress_source: str = ""
    fem: object = field(default=None, repr=False)

    # -- matrices ---------------------------------------------------------------------
    @property
    def length(self) -> float:
        return self.profile.length

    @property
    def stiffness(self) -> np.ndarray:
        """K = C^-1 [N/m, N/rad, N m/rad]."""
        return np.linalg.inv(self.compliance)

    @property
    def modulus(self) -> tuple[float, float]:
        """(E', G) of the plane model [Pa]."""
        E, nu = effective_modulus(self.material, self.plane)
        return E, E / (2.0 * (1.0 + nu))

    # -- distribution and segments ----------------------------------------------------
    def pieces(self, x_bounds) -> np.ndarray:
        """Compliance carried by [x_k, x_k+1], in the hinge-end load basis, (n, 3, 3)."""
        xb = np.asarray(x_bounds, dtype=float)
        if self.dist_x is None:
            E, G = self.modulus
            raw = beam.integrated_distribution(self.profile, self.width, E, G, xb)
            total = beam.integrated_compliance(self.profile, self.width, E, G)
        else:
            cum = np.stack([np.interp(xb, self.dist_x, self.dist_G[:, i, j])
                            for i in range(3) for j in range(3)], axis=-1).reshape(-1, 3, 3)
            raw = np.diff(cum, axis=0)
            total = self.dist_G[-1]
        # Congruence S C_dist S^T = C: each piece stays positive definite and the pieces
        # add up to the model's compliance exactly (S = I when they already do).
        if np.allclose(total, self.compliance, rtol=1e-13, atol=0.0):
            return raw
        S = _sqrtm_psd(self.compliance) @ _sqrtm_psd(total, inverse=True)
        return np.einsum("ij,njk,lk->nil", S, raw, S)

    def segments(self, n: int, start: float = 0.0, end: float | None = None) -> Segments:
        """The hinge cut into n equal-length segments (paper eq. 3); between ``start`` and
        ``end`` [m along x] when its end stubs belong to elastic bodies."""
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError([f"segments: must be a whole number >= 1, got {n!r}"])
        end = self.length if end is None else float(end)
        xb = np.linspace(float(start), end, int(n) + 1)
        pieces = self.pieces(xb)
        local = np.empty_like(pieces)
        for k in range(int(n)):
            Ti = np.linalg.inv(segment_transfer(self.length, xb[k + 1]))
            local[k] = Ti.T @ pieces[k] @ Ti
            local[k] = 0.5 * (local[k] + local[k].T)
        m, xc, inertia = beam.mass_properties(self.profile, self.width,
                                              self.material.density, xb)
        return Segments(xb, local, m, xc, inertia)

    @property
    def mass(self) -> float:
        m, _, _ = beam.mass_properties(self.profile, self.width, self.material.density,
                                       [0.0, self.length])
        return float(m[0])

    # -- stress -------------------------------------------------------------------------
    def peak_stress(self, load) -> np.ndarray:
        """Peak surface stress [Pa] for load(s) (Fx, Fy, Mz) at the free end, shape (..., 3)."""
        L = np.asarray(load, dtype=float)
        return np.max(np.abs(L @ self.stress_matrix.T), axis=-1)

    def stress_ratio(self, load) -> np.ndarray:
        """Peak stress over the yield strength (1 = yield)."""
        return self.peak_stress(load) / self.material.yield_strength

    def allowed_loads(self) -> np.ndarray:
        """|Fx|, |Fy|, |Mz| that, each alone, bring the peak stress to the yield strength."""
        return self.material.yield_strength / np.max(np.abs(self.stress_matrix), axis=0)

    def stress_concentration(self) -> tuple[float, float]:
        """Kt in bending and in tension: peak stress over 6M/(w t^2) and N/(w t) at the neck."""
        t = self.profile.min_thickness
        peak = np.max(np.abs(self.stress_matrix), axis=0)
        return (float(peak[2] * self.width * t * t / 6.0), float(peak[0] * self.width * t))


#: the longest hinge per thickness at its neck: flexure hinges are 0.1 to some 100 times
#: longer than thick; past this a hinge is a wire, and its quadrature panels (half a
#: thickness each) and FEM mesh would grow without bound (10 mm at 1 nm: 2e7 panels)
MAX_SLENDERNESS = 1e4


def _check_slenderness(profile: Profile) -> None:
    t, length = profile.min_thickness, profile.length
    if length > MAX_SLENDERNESS * t:
        raise InputError([f"thickness: {t:g} m at the neck of a {length:g} m long hinge is a "
                          f"slenderness of {length / t:.3g}; at most {MAX_SLENDERNESS:g} (a "
                          f"thicker or shorter hinge)"])


def _check_common(width, plane, method) -> float:
    p = Problems()
    try:
        w = float(width)
    except (TypeError, ValueError, OverflowError):
        w = math.nan
        p.add("width", f"must be a number, got {width!r}")
    else:
        lo, hi = LENGTH_RANGE
        if not (math.isfinite(w) and lo <= w <= hi):
            p.add("width", f"must be a length from {lo:g} to {hi:g} m, got {width!r}")
    if plane not in ("stress", "strain"):
        p.add("plane", f"must be 'stress' or 'strain', got {plane!r}")
    if method not in METHODS:
        p.add("method", f"must be one of {', '.join(METHODS)}, got {method!r}")
    p.raise_if_any()
    return w


def _fem_stress(sol: "fem.FemSolution", profile: Profile, width: float, nu: float, plane: str):
    l = profile.length
    S = sol.surface_stress.copy()
    S[:, :2] /= width * l
    S[:, 2] /= width * l * l
    if plane == "strain":
        # sigma_z = nu sigma_t on the free surface: von Mises = |sigma_t| sqrt(1 - nu + nu^2)
        S *= math.sqrt(1.0 - nu + nu * nu)
    return sol.surface_x * l, sol.surface_side, S


def hinge_model(profile: Profile, width: float, material: Material,
                method: str = "default", plane: str = "stress", progress=None,
                use_cache: bool = True) -> HingeModel:
    """Build the model of one hinge (see the module docstring for the methods)."""
    w = _check_common(width, plane, method)
    _check_slenderness(profile)
    E, nu2d = effective_modulus(material, plane)
    G = E / (2.0 * (1.0 + nu2d))
    l = profile.length
    scale = np.array([1.0, 1.0, 1.0 / l])
    to_si = np.outer(scale, scale) / (E * w)
    common = dict(profile=profile, width=w, material=material, plane=plane, method=method)

    if method in ("default", "fem"):
        if method == "default":
            sol = fem.fast(profile, nu2d, use_cache=use_cache)
            C = sol.compliance * to_si
            record = sol
        else:
            record = fem.converged(profile, nu2d, progress=progress, use_cache=use_cache)
            sol = record.finest
            C = record.compliance * to_si
        sx, side, S = _fem_stress(sol, profile, w, material.poisson_ratio, plane)
        return HingeModel(**common, compliance=C, dist_x=sol.x_nodes * l,
                          dist_G=sol.energy * to_si, stress_x=sx, stress_side=side,
                          stress_matrix=S, stress_source="2-D FEM surface stress", fem=record)

    if method == "integrated":
        C = beam.integrated_compliance(profile, w, E, G)
    else:
        C = beam.closed_form_compliance(profile, w, E, G)
        if C is None:
            raise InputError([f"method: no closed form for a {profile.kind} profile; use "
                              f"'integrated', 'default' or 'fem'"])
    sx, side, S = beam.nominal_surface_stress(profile, w)
    return HingeModel(**common, compliance=C, stress_x=sx, stress_side=side, stress_matrix=S,
                      stress_source="beam theory, no stress concentration")
