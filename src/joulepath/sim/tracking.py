"""Path tracking for closed-loop drives: a planned chain of arcs as a dense reference, and steering laws on it.

Pure functions of poses and arrays (no MuJoCo): `Simulator.drive_path` calls them every control period.

Kinematics of the centre-articulated rover about its pivot (no lateral wheel slip; a = wheelbase / 2, φ the
articulation angle, θ the pivot heading, s the distance driven, y the pivot's lateral position)::

    θ' = κ = sin(φ/2) / a,      y' = sin(θ) − a·φ' / (2 cos(φ/2))

The second term makes the pivot non-minimum-phase: steering left first pushes it to the right (by ≈ a·Δφ/2, up to
0.2 m for a full swing). Pure pursuit on the pivot (`PurePursuit`, measured in docs/sim.md) therefore oscillates
and cannot follow a curvature step. Linearised, the point z = y + a·φ/2 is a plain double integrator,
z'' = φ / (2a), and y = z − a²·z''. So the pivot follows the planned chain *exactly* when z'' — the commanded
curvature — is the planned curvature filtered by (1 − a²·d²/ds²)⁻¹, a two-sided exponential kernel
e^(−|Δs|/a) / (2a): the steering starts turning ≈ a before a curvature step and finishes ≈ a after it.
`PreviewTracker` (the default) uses that as feed-forward (the planned path is known ahead, so the kernel's
non-causal half is available) and closes the loop on z, which has no wrong-way response.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from joulepath.lattice import Lattice, arc_poses, wrap_angle

REFERENCE_STEP = 0.005
"""Spacing [m] of the dense reference samples."""


@dataclass(frozen=True)
class Reference:
    """A chain of arcs sampled densely along its arc length.

    Attributes
    ----------
    s : (m,) float
        Arc-length coordinate [m]; 0 at the first edge's start pose, ``k · length`` at the last edge's end.
    poses : (m, 3) float
        Reference pivot poses (x, y, yaw) at ``s``.
    length : float
        Arc length of one edge [m].
    n_edges : int
    """

    s: np.ndarray
    poses: np.ndarray
    length: float
    n_edges: int
    curvature: np.ndarray
    """(m,) planned curvature [1/m] at each sample."""
    feedforward: np.ndarray
    """(m,) planned curvature filtered by the articulation kernel (`smooth_curvature`) [1/m]."""

    @property
    def total(self) -> float:
        """Arc length of the planned chain [m] (the reference extends past both of its ends)."""
        return self.length * self.n_edges


def smooth_curvature(curvature: np.ndarray, step: float, scale: float) -> np.ndarray:
    """Curvature samples (m,) [1/m] every ``step`` [m] convolved with e^(−|Δs|/scale) / (2·scale).

    The kernel is truncated at ±6·scale and renormalised; the ends are padded with their own values.
    """
    half = int(np.ceil(6.0 * scale / step))
    u = np.arange(-half, half + 1) * step
    kern = np.exp(-np.abs(u) / scale)
    kern /= kern.sum()
    padded = np.concatenate([np.full(half, curvature[0]), curvature, np.full(half, curvature[-1])])
    return np.convolve(padded, kern, mode="valid")


def reference(poses: np.ndarray, primitives: np.ndarray, lattice: Lattice, before: float = 0.0,
              after: float = 0.0, step: float = REFERENCE_STEP, smoothing: float = 0.3125) -> Reference:
    """Dense reference of the chain of ``primitives`` (k,) from edge start poses ``poses`` (k, 3).

    The first arc is extended ``before`` [m] backwards (the run-in), the last one ``after`` [m] forwards (room
    for the look-ahead at the goal). Each edge is sampled from its own start pose, so a chain whose poses do not
    join exactly (rounded plan.json poses) is followed edge by edge. ``smoothing`` [m] is the feed-forward
    kernel's length, the rover's half wheelbase (`smooth_curvature`).
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    k = lattice.curvature(primitives)
    n = poses.shape[0]
    per = int(np.ceil(lattice.length / step))
    local = np.arange(per) * (lattice.length / per)
    segs_s, segs_p, segs_k = [], [], []
    if before > 0.0:
        sb = -np.arange(int(np.ceil(before / step)), 0, -1) * step
        segs_s.append(sb)
        segs_p.append(arc_poses(poses[:1], k[:1], sb)[0])
        segs_k.append(np.full(sb.shape, k[0]))
    for j in range(n):
        segs_s.append(j * lattice.length + local)
        segs_p.append(arc_poses(poses[j:j + 1], k[j:j + 1], local)[0])
        segs_k.append(np.full(local.shape, k[j]))
    sa = np.arange(0, int(np.ceil(after / step)) + 1) * step
    segs_s.append(n * lattice.length + sa)
    segs_p.append(arc_poses(poses[-1:], k[-1:], lattice.length + sa)[0])
    segs_k.append(np.full(sa.shape, k[-1]))
    kappa = np.concatenate(segs_k)
    ff = smooth_curvature(kappa, step, smoothing) if smoothing > 0.0 else kappa
    return Reference(np.concatenate(segs_s), np.concatenate(segs_p), float(lattice.length), n, kappa, ff)


def project(ref: Reference, xy: np.ndarray, hint: int, window: int = 400) -> tuple[np.ndarray, np.ndarray,
                                                                                     np.ndarray]:
    """Nearest reference samples of points ``xy`` (b, 2) within ``window`` samples after ``hint`` (20 before).

    Returns
    -------
    index : (b,) int
        Nearest reference sample.
    s : (b,) float
        Arc-length coordinate [m] of the projection (nearest sample + the along-track offset).
    cross : (b,) float
        Signed cross-track error [m], > 0 when the point lies left of the reference.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    lo = max(0, hint - 20)
    hi = min(ref.s.shape[0], hint + window)
    p = ref.poses[lo:hi]
    d2 = (xy[:, None, 0] - p[None, :, 0]) ** 2 + (xy[:, None, 1] - p[None, :, 1]) ** 2
    idx = lo + d2.argmin(axis=1)
    r = ref.poses[idx]
    dx, dy = xy[:, 0] - r[:, 0], xy[:, 1] - r[:, 1]
    c, sn = np.cos(r[:, 2]), np.sin(r[:, 2])
    return idx, ref.s[idx] + dx * c + dy * sn, -dx * sn + dy * c


@dataclass(frozen=True)
class PreviewTracker:
    """Feed-forward of the filtered planned curvature plus feedback on the minimum-phase point (module doc).

    ``φ* = φ_ff(s) − 2a·(ω²·e_z + 2ζω·e_θ)``, with ``φ_ff = φ(κ_ff(s))``, ``e_z = e_y + a·(φ − φ_ff)/2`` the
    lateral error of z = y + a·φ/2 and ``e_θ`` the heading error against z's reference heading (the path's plus
    ``a/2 · dφ_ff/ds``), all at the projection's arc length s; in distance, the errors decay as a critically
    damped second-order system of length ``1/ω``.

    Parameters
    ----------
    convergence : float
        1/ω [m]: the distance over which an error is corrected.
    damping : float
        ζ.
    max_curvature : float
        Clamp on the commanded pivot curvature [1/m].
    """

    convergence: float = 1.0
    damping: float = 1.0
    max_curvature: float = 1.5

    def steer(self, ref: Reference, pose: np.ndarray, s: float, cross: float, phi: float, half_wheelbase: float
              ) -> float:
        """Articulation set-point [rad] for pivot ``pose`` (3,) at arc length ``s`` [m], lateral error ``cross``
        [m] (> 0 left of the path), measured articulation ``phi`` [rad]."""
        a = half_wheelbase
        i = int(np.clip(np.searchsorted(ref.s, s, side="right") - 1, 0, ref.s.shape[0] - 2))
        u = (s - ref.s[i]) / (ref.s[i + 1] - ref.s[i])  # within the sample interval (interpolated, no sawtooth)
        phi_i = 2.0 * np.arcsin(np.clip(a * ref.feedforward[i:i + 2], -1.0, 1.0))
        phi_ff = (1.0 - u) * phi_i[0] + u * phi_i[1]
        # z's heading on the reference: the path's plus a/2 · dφ_ff/ds (z = y + a·φ/2).
        theta_z = ref.poses[i, 2] + ref.curvature[i] * (s - ref.s[i]) + 0.5 * a * (phi_i[1] - phi_i[0]) / (
            ref.s[i + 1] - ref.s[i])
        e_theta = float(wrap_angle(pose[2] - theta_z))
        e_z = cross + 0.5 * a * (phi - phi_ff)
        w = 1.0 / self.convergence
        cmd = phi_ff - 2.0 * a * (w * w * e_z + 2.0 * self.damping * w * e_theta)
        lim = 2.0 * np.arcsin(min(a * self.max_curvature, 1.0))
        return float(np.clip(cmd, -lim, lim))


@dataclass(frozen=True)
class PurePursuit:
    """Pure-pursuit steering on the pivot: aim at the reference point ``lookahead`` ahead of the projection.

    Parameters
    ----------
    lookahead : float
        Look-ahead distance along the reference [m].
    max_curvature : float
        Clamp on the commanded pivot curvature [1/m].
    """

    lookahead: float = 0.25
    max_curvature: float = 1.5

    def steer(self, ref: Reference, pose: np.ndarray, s: float, cross: float, phi: float, half_wheelbase: float
              ) -> float:
        """Articulation set-point [rad] (`PreviewTracker.steer`'s arguments; only ``pose`` and ``s`` are used)."""
        k = self.curvature(ref, pose, s)
        return float(2.0 * np.arcsin(np.clip(half_wheelbase * k, -1.0, 1.0)))

    def curvature(self, ref: Reference, pose: np.ndarray, s: float) -> float:
        """Commanded pivot curvature [1/m] for pivot pose ``pose`` (3,) projected at arc length ``s`` [m]."""
        i = int(np.clip(np.searchsorted(ref.s, s + self.lookahead), 0, ref.s.shape[0] - 1))
        target = ref.poses[i]
        dx, dy = target[0] - pose[0], target[1] - pose[1]
        c, sn = np.cos(pose[2]), np.sin(pose[2])
        ahead, left = dx * c + dy * sn, -dx * sn + dy * c
        d2 = max(ahead * ahead + left * left, 1e-6)
        return float(np.clip(2.0 * left / d2, -self.max_curvature, self.max_curvature))


def heading_error(ref: Reference, index: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(b,) heading [rad] minus the reference heading at samples ``index`` (b,), wrapped to (−π, π]."""
    return wrap_angle(np.asarray(yaw) - ref.poses[np.asarray(index), 2])
