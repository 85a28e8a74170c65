"""`RampModel`: the inclination-based baseline (the paper's RampModel, after Gruning et al.), and the planner's
heuristic constants.

Steady state on the plane fitted under the edge (pitch θ along the chord heading, roll φ), driven at speed v
over the arc length L with chord length c(κ) = L·sinc(κL/2):

* mean tractive force at the wheels [N]::

      F = a_g · tan θ · c/L  +  a_rr · cos θ · cos φ  +  a_k · |κ|

  (gravity: the climb of a chord on a plane is c·tan θ; rolling resistance ∝ the normal load; a turning term);
* mechanical power P_m = F·v shared by the four wheel motors (τ = F·r/4 each, ω = v/r);
* electrical power, paper eq. (3) per motor: ``P_e = P_m/η + 4·(τ/(K_T·g_r·η))²·R_a`` with η = 0.83 when
  motoring (P_m ≥ 0) and η = 3.33 when generating (so 1/3.33 of the mechanical power is recovered), copper loss
  always consumed;
* over the edge's time T = L/v the net energy is T·P_e. Consumption and recovery are its positive and negative
  parts, smoothed by a fitted power scale s [W] so that the mix of motoring and braking wheels on gentle slopes
  is represented while the net stays exact::

      E_c = T·s·softplus(P_e/s),   E_r = T·s·softplus(−P_e/s),   E_c − E_r = T·P_e.

Fitted by least squares (``fit``): a_g [N] (≈ m·g), a_rr [N] (≈ C_rr·m·g), a_k [N·m] and s [W]; the
efficiencies, motor constants, wheel radius and speed come from the RoverSpec.

Heuristic (``fit_heuristic``): ``H = (G·θ + β)·d`` with θ the chord inclination [deg], d its length [m],
G = G_up for θ ≥ 0 and G_down for θ < 0. The constants are the tightest *optimistic envelope* of the ramps
data: a linear programme maximises Σ H_i/d_i subject to H_i/d_i ≤ (E_c − E_r)_i / d_i for every sample, so H
never exceeds the measured net energy per chord metre on the ramps.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from joulepath.errors import ModelFileError
from joulepath.lattice import Lattice
from joulepath.models.base import EnergyPrediction, bounded
from joulepath.rover import RoverSpec, default_spec

if TYPE_CHECKING:
    from joulepath.features.edges import EdgeBatch

RAMP_FORMAT = "joulepath.ramp"
RAMP_VERSION = 1
GRAVITY = 9.81


@dataclass(frozen=True)
class RampCoefficients:
    """Fitted coefficients of the steady-state model (see module docstring)."""

    a_g: float
    """Gravity coefficient [N] (≈ total mass · g)."""
    a_rr: float
    """Rolling-resistance force on the flat [N]."""
    a_k: float
    """Turning resistance [N per 1/m of |curvature|]."""
    s: float
    """Consumption/recovery mixing power scale [W]."""


@dataclass(frozen=True)
class InclinationHeuristic:
    """The paper's planner heuristic ``H = (G·θ + β)·d`` [J], θ [deg], d [m], with constants fitted on ramps.

    Not to be confused with `joulepath.planning.Heuristic`, the protocol every planner heuristic follows.
    """

    G_up: float
    """J/m per degree, θ ≥ 0."""
    G_down: float
    """J/m per degree, θ < 0."""
    beta: float
    """J/m."""

    def __call__(self, theta_deg: np.ndarray, distance: np.ndarray) -> np.ndarray:
        """(n,) H [J] for inclinations θ (n,) [deg] and distances d (n,) [m]."""
        t = np.asarray(theta_deg, dtype=np.float64)
        return (np.where(t >= 0, self.G_up, self.G_down) * t + self.beta) * np.asarray(distance, dtype=np.float64)


Heuristic = InclinationHeuristic
"""Former name of `InclinationHeuristic` (kept for importers of ``joulepath.models.ramp.Heuristic``)."""


def _softplus(x: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, x)


class RampModel:
    """Inclination-based steady-state energy model (see module docstring).

    Parameters
    ----------
    spec : RoverSpec, optional
        Supplies motor constants, wheel radius, speed and the initial guesses (default: the shipped rover).
    lattice : Lattice, optional
        Supplies the arc length L (default ``Lattice()``).
    """

    name = "ramp"

    def __init__(self, spec: RoverSpec | None = None, lattice: Lattice | None = None) -> None:
        self.spec = spec
        self.lattice = lattice

    # ------------------------------------------------------------------ physics
    def _spec(self) -> RoverSpec:
        return self.spec or default_spec()

    def _length(self) -> float:
        return (self.lattice or Lattice()).length

    def initial_coefficients(self) -> RampCoefficients:
        """Physical first guesses from the spec: m·g, C_rr·m·g (C_rr = rolling length / wheel radius), 0, 0.5 W."""
        sp = self._spec()
        mg = sp.mass.total * GRAVITY
        return RampCoefficients(a_g=mg, a_rr=sp.contact.rolling_friction / sp.geometry.wheel_radius * mg,
                                a_k=0.0, s=0.5)

    def net_power(self, coef: RampCoefficients, pitch: np.ndarray, roll: np.ndarray, curvature: np.ndarray,
                  speed: np.ndarray | float | None = None) -> np.ndarray:
        """(n,) steady-state electrical power P_e [W] of all wheel motors (> 0 consumed)."""
        sp = self._spec()
        m = sp.motor
        v = sp.control.speed if speed is None else np.asarray(speed, dtype=np.float64)
        L = self._length()
        k = np.asarray(curvature, dtype=np.float64)
        half = 0.5 * k * L
        chord_ratio = np.where(np.abs(half) < 1e-9, 1.0, np.sin(half) / np.where(np.abs(half) < 1e-9, 1.0, half))
        th, ph = np.asarray(pitch, dtype=np.float64), np.asarray(roll, dtype=np.float64)
        force = coef.a_g * np.tan(th) * chord_ratio + coef.a_rr * np.cos(th) * np.cos(ph) + coef.a_k * np.abs(k)
        p_mech = force * v
        eta = np.where(p_mech >= 0, m.efficiency_forward, m.efficiency_reverse)
        tau = force * sp.geometry.wheel_radius / 4.0
        copper = 4.0 * (tau / (m.torque_constant * m.gear_ratio * eta)) ** 2 * m.armature_resistance
        return p_mech / eta + copper

    def energies(self, coef: RampCoefficients, pitch: np.ndarray, roll: np.ndarray, curvature: np.ndarray,
                 speed: np.ndarray | float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """((n,), (n,)) E_c, E_r [J] of the model with coefficients ``coef``."""
        sp = self._spec()
        v = sp.control.speed if speed is None else np.asarray(speed, dtype=np.float64)
        T = self._length() / v
        p = self.net_power(coef, pitch, roll, curvature, speed)
        s = max(coef.s, 1e-9)
        return T * s * _softplus(p / s), T * s * _softplus(-p / s)

    # ------------------------------------------------------------------ fitting
    def fit(self, pitch: np.ndarray, roll: np.ndarray, curvature: np.ndarray, energy_consumed: np.ndarray,
            energy_recovered: np.ndarray, speed: np.ndarray | float | None = None) -> RampModel:
        """Least-squares fit of (a_g, a_rr, a_k, s) to measured E_c and E_r.

        Parameters
        ----------
        pitch, roll : (n,) float
            Of the plane fitted under each edge [rad] (``EdgeFeatures.pitch/roll``).
        curvature : (n,) float [1/m]
        energy_consumed, energy_recovered : (n,) float [J]
        speed : (n,) float or float, optional [m/s]; default the spec's.
        """
        from scipy.optimize import least_squares

        ec = np.asarray(energy_consumed, dtype=np.float64)
        er = np.asarray(energy_recovered, dtype=np.float64)
        if ec.size < 4:
            raise ValueError(f"RampModel needs at least 4 samples, got {ec.size}")
        c0 = self.initial_coefficients()

        def unpack(p: np.ndarray) -> RampCoefficients:
            return RampCoefficients(a_g=float(p[0]), a_rr=float(p[1]), a_k=float(p[2]), s=math.exp(float(p[3])))

        def residual(p: np.ndarray) -> np.ndarray:
            pc, pr = self.energies(unpack(p), pitch, roll, curvature, speed)
            return np.concatenate([pc - ec, pr - er])

        x0 = np.array([c0.a_g, c0.a_rr, c0.a_k, math.log(c0.s)])
        res = least_squares(residual, x0, x_scale=np.array([c0.a_g, max(c0.a_rr, 1.0), 1.0, 1.0]),
                            method="trf", max_nfev=2000)
        self.coef_ = unpack(res.x)
        self.n_samples_ = int(ec.size)
        self.rmse_ = float(np.sqrt(np.mean(res.fun ** 2)))
        return self

    def fit_heuristic(self, theta_deg: np.ndarray, distance: np.ndarray, net_energy: np.ndarray) -> RampModel:
        """Fit G_up, G_down, β as the optimistic envelope of samples (θ [deg], d [m], E_c − E_r [J]); see module."""
        from scipy.optimize import linprog

        t = np.asarray(theta_deg, dtype=np.float64)
        d = np.asarray(distance, dtype=np.float64)
        e = np.asarray(net_energy, dtype=np.float64) / np.maximum(d, 1e-9)  # J per chord metre
        up = t >= 0
        # variables [G_up, G_down, beta]; constraints G·θ + β ≤ e per sample.
        a = np.stack([np.where(up, t, 0.0), np.where(up, 0.0, t), np.ones_like(t)], axis=1)
        bounds = [(0.0, None if up.any() else 0.0), (0.0, None if (~up).any() else 0.0), (None, None)]
        res = linprog(-a.sum(axis=0), A_ub=a, b_ub=e, bounds=bounds, method="highs")
        if not res.success:
            raise ValueError(f"heuristic envelope fit failed: {res.message}")
        g_up, g_down, beta = (float(v) for v in res.x)
        # Shave a hair so floating point never lets H exceed a sample.
        slack = float(np.min(e - a @ res.x))
        self.heuristic_ = InclinationHeuristic(G_up=g_up, G_down=g_down, beta=beta + min(slack, 0.0) - 1e-9)
        return self

    # ------------------------------------------------------------------ prediction
    def _check_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise RuntimeError("RampModel is not fitted: call fit() or RampModel.load()")

    def predict_arrays(self, pitch: np.ndarray, roll: np.ndarray, curvature: np.ndarray,
                       speed: np.ndarray | float | None = None) -> EnergyPrediction:
        """(E_c, E_r) [J] from plane pitch, roll [rad] and curvature [1/m], each (n,)."""
        self._check_fitted()
        ec, er = self.energies(self.coef_, np.nan_to_num(pitch), np.nan_to_num(roll), curvature, speed)
        return EnergyPrediction(np.asarray(ec, dtype=np.float64).reshape(-1),
                                np.asarray(er, dtype=np.float64).reshape(-1))

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        """(E_c, E_r) [J] from the edges' fitted-plane pitch and roll and their curvatures."""
        if len(edges) == 0:
            return EnergyPrediction(np.zeros(0), np.zeros(0))
        f = edges.features
        return bounded(self.predict_arrays(f.pitch, f.roll, edges.curvatures, edges.spec.control.speed), edges)

    # ------------------------------------------------------------------ persistence
    def to_dict(self, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
        self._check_fitted()
        h = getattr(self, "heuristic_", None)
        return {
            "format": RAMP_FORMAT, "version": RAMP_VERSION,
            "spec_hash": self._spec().hash,
            "arc_length": self._length(),
            "coefficients": {"a_g": self.coef_.a_g, "a_rr": self.coef_.a_rr, "a_k": self.coef_.a_k,
                             "s": self.coef_.s},
            "heuristic": None if h is None else {"G_up": h.G_up, "G_down": h.G_down, "beta": h.beta},
            "metadata": {"n_samples": getattr(self, "n_samples_", None), "rmse": getattr(self, "rmse_", None),
                         **(getattr(self, "metadata_", {}) or {}), **(metadata or {})},
        }

    def save(self, path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
        """Write ``ramp.json`` atomically (a failed write leaves the previous file as it was)."""
        from joulepath.fileio import write_text

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        return write_text(path, json.dumps(self.to_dict(metadata), indent=2, sort_keys=True) + "\n")

    @classmethod
    def load(cls, path: str | Path, spec: RoverSpec | None = None) -> RampModel:
        """Read ``ramp.json``; ModelFileError if missing, corrupt or made for another rover spec."""
        from joulepath.models.checkpoint import check_spec

        path = Path(path)
        if not path.is_file():
            raise ModelFileError(f"{path}: model file not found")
        try:
            d = json.loads(path.read_text())
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise ModelFileError(f"{path}: not valid JSON ({type(exc).__name__})") from None
        if not isinstance(d, dict) or d.get("format") != RAMP_FORMAT:
            raise ModelFileError(f"{path}: not a joulepath RampModel file")
        check_spec(path, d.get("spec_hash"), spec)
        try:
            model = cls(spec=spec)
            c = d["coefficients"]
            model.coef_ = RampCoefficients(float(c["a_g"]), float(c["a_rr"]), float(c["a_k"]), float(c["s"]))
            if d.get("heuristic"):
                h = d["heuristic"]
                model.heuristic_ = InclinationHeuristic(float(h["G_up"]), float(h["G_down"]), float(h["beta"]))
            model.metadata_ = dict(d.get("metadata") or {})
            model.n_samples_ = model.metadata_.get("n_samples")
            model.rmse_ = model.metadata_.get("rmse")
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{path}: inconsistent RampModel file ({type(exc).__name__}: {exc})") from None
        if abs(float(d.get("arc_length", model._length())) - model._length()) > 1e-9:
            raise ModelFileError(f"{path}: fitted for arcs of {d.get('arc_length')} m, not {model._length()} m")
        return model
