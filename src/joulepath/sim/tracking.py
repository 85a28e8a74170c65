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


def arc_reference(start: np.ndarray, curvature: float, length: float, before: float = 0.0, after: float = 0.0,
                  step: float = REFERENCE_STEP, smoothing: float = 0.3125) -> Reference:
    """Dense reference of one arc of ``curvature`` [1/m] and ``length`` [m] from pose ``start`` (3,) (a terminal
    approach segment, `ApproachSegment`, in its travel frame); extended ``before`` / ``after`` [m] as `reference`.
    """
    start = np.asarray(start, dtype=np.float64).reshape(1, 3)
    lo = -int(np.ceil(before / step)) * step if before > 0.0 else 0.0
    n = int(np.ceil((length + after - lo) / step)) + 1
    s = lo + np.arange(n) * step
    kappa = np.full(n, float(curvature))
    ff = smooth_curvature(kappa, step, smoothing) if smoothing > 0.0 else kappa
    return Reference(s, arc_poses(start, np.array([float(curvature)]), s)[0], float(length), 1, kappa, ff)


@dataclass(frozen=True)
class ApproachSegment:
    """One arc of a terminal approach (`terminal_approach`), described in its *travel* frame.

    Attributes
    ----------
    start : (3,) float
        Pivot pose (x, y, travel heading) [m, m, rad] where the segment starts; the body heading is the travel
        heading for ``direction = 1`` and the travel heading − π when reversing.
    curvature : float
        Signed curvature [1/m] of the pivot's path in the travel frame (> 0 turns left as seen driving it).
    length : float
        Arc length [m] (> 0).
    direction : int
        +1 forwards, −1 backwards.
    """

    start: np.ndarray
    curvature: float
    length: float
    direction: int

    @property
    def end(self) -> np.ndarray:
        """(3,) pivot pose in the travel frame at the segment's end."""
        return arc_poses(self.start[None], np.array([self.curvature]), np.array([self.length]))[0, 0]


def _arc_end(x: np.ndarray, y: np.ndarray, th: np.ndarray, k: np.ndarray, s: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """End (x, y, yaw) of arcs of curvature ``k`` and signed length ``s`` from (x, y, th) (broadcast arrays)."""
    ks = k * s
    small = np.abs(k) < 1e-9
    kk = np.where(small, 1.0, k)
    sx = np.where(small, s, np.sin(ks) / kk)
    cy = np.where(small, 0.0, (1.0 - np.cos(ks)) / kk)
    c, sn = np.cos(th), np.sin(th)
    return x + c * sx - sn * cy, y + sn * sx + c * cy, th + ks


def swing_shift(phi_from: np.ndarray, phi_to: np.ndarray, half_wheelbase: float) -> np.ndarray:
    """Sideways shift [m] of the pivot (> 0 to the left of its heading) when the articulation swings from
    ``phi_from`` to ``phi_to`` [rad] at rest with no-skid wheel speeds (`articulating_wheel_speeds` at speed 0):
    y' = −a·φ'/(2 cos(φ/2)) integrates to −a·(asinh tan(φ_to/2) − asinh tan(φ_from/2)); the heading is kept."""
    a = half_wheelbase
    return -a * (np.arcsinh(np.tan(0.5 * np.asarray(phi_to))) - np.arcsinh(np.tan(0.5 * np.asarray(phi_from))))


def terminal_approach(pose: np.ndarray, goal: np.ndarray, max_curvature: float = 1.0, max_length: float = 1.5,
                      tolerance: float = 0.05, step: float = 0.05, n_curvatures: int = 21, reverse: bool = True,
                      cusp_margin: float = 0.0, articulation: float = 0.0, half_wheelbase: float = 0.0
                      ) -> list[ApproachSegment]:
    """The shortest short manoeuvre that brings the pivot from body pose ``pose`` (3,) to within ``tolerance``
    [m] of ``goal`` (2,): one forward arc, or one backward arc then one forward arc (a cusp, as a real rover backs
    up to reach a point beside or behind it, which no short forward path with |κ| ≤ ``max_curvature`` reaches).

    Each arc starts with the articulation swung at rest to the arc's (from ``articulation`` [rad] for the first),
    which moves the pivot sideways (`swing_shift`, with ``half_wheelbase`` a [m]; 0 ignores it); the returned
    segments start where the swings leave the pivot. Searched on a grid: curvatures ``n_curvatures`` values in
    [−max_curvature, max_curvature] [1/m], lengths every ``step`` [m], total length ≤ ``max_length`` [m]. Among the
    manoeuvres that end within ``tolerance`` the shortest wins (a forward arc before any cusp); when none does, the
    one ending nearest the goal. Returns [] when no manoeuvre ends nearer the goal than ``pose`` already is by more
    than ``tolerance``. ``reverse=False`` searches forward arcs only (the second half, re-planned at the cusp).
    The forward arc after a cusp keeps |κ| ≤ ``max_curvature − cusp_margin``, so its re-planning has curvature to
    spare.
    """
    pose = np.asarray(pose, dtype=np.float64).reshape(3)
    gx, gy = (float(v) for v in np.asarray(goal, dtype=np.float64).reshape(-1)[:2])
    here = float(np.hypot(gx - pose[0], gy - pose[1]))
    a = float(half_wheelbase)
    ks = np.linspace(-max_curvature, max_curvature, n_curvatures)
    phis = 2.0 * np.arcsin(np.clip(a * ks, -1.0, 1.0))  # body articulation of each curvature (either direction)
    ls = np.arange(1, int(np.floor(max_length / step + 1e-9)) + 1) * step
    lat = np.array([-np.sin(pose[2]), np.cos(pose[2])])
    sh = swing_shift(articulation, phis, a) if a > 0.0 else np.zeros_like(ks)
    x0, y0 = pose[0] + sh * lat[0], pose[1] + sh * lat[1]  # (nk,) start of the first arc, per curvature
    # One forward arc: (k, l).
    x1, y1, _ = _arc_end(x0[:, None], y0[:, None], pose[2], ks[:, None], ls[None, :])
    d1 = np.hypot(x1 - gx, y1 - gy)
    len1 = np.broadcast_to(ls[None, :], d1.shape)
    # Backwards (body curvature kb, length l1), then forwards (k2, l2): (kb, l1, k2, l2).
    xb, yb, tb = _arc_end(x0[:, None], y0[:, None], pose[2], ks[:, None], -ls[None, :])
    sh2 = swing_shift(phis[:, None], phis[None, :], a) if a > 0.0 else np.zeros((ks.size, ks.size))
    xc = xb[:, :, None] - sh2[:, None, :] * np.sin(tb)[:, :, None]  # (kb, l1, k2): after the swing at the cusp
    yc = yb[:, :, None] + sh2[:, None, :] * np.cos(tb)[:, :, None]
    x2, y2, _ = _arc_end(xc[..., None], yc[..., None], tb[:, :, None, None], ks[None, None, :, None],
                         ls[None, None, None, :])
    d2 = np.hypot(x2 - gx, y2 - gy)
    len2 = ls[None, :, None, None] + ls[None, None, None, :]
    spare = np.abs(ks)[None, None, :, None] <= max_curvature - cusp_margin + 1e-12
    d2 = np.where((len2 <= max_length + 1e-9) & spare & reverse, d2, np.inf)
    good1, good2 = d1 <= tolerance, d2 <= tolerance
    if good1.any():
        i = np.unravel_index(np.argmin(np.where(good1, len1 + 1e-3 * d1, np.inf)), d1.shape)
        kind, miss = "fwd", float(d1[i])
    elif good2.any():
        i = np.unravel_index(np.argmin(np.where(good2, len2 + 1e-3 * d2, np.inf)), d2.shape)
        kind, miss = "rev", float(d2[i])
    else:
        i1 = np.unravel_index(np.argmin(d1), d1.shape)
        i2 = np.unravel_index(np.argmin(d2), d2.shape)
        kind, i, miss = ("fwd", i1, float(d1[i1])) if d1[i1] <= d2[i2] else ("rev", i2, float(d2[i2]))
    if miss >= here - tolerance:
        return []
    if kind == "fwd":
        return [ApproachSegment(np.array([x0[i[0]], y0[i[0]], pose[2]]), float(ks[i[0]]), float(ls[i[1]]), 1)]
    kb, l1, k2, l2 = float(ks[i[0]]), float(ls[i[1]]), float(ks[i[2]]), float(ls[i[3]])
    back = ApproachSegment(np.array([x0[i[0]], y0[i[0]], float(wrap_angle(pose[2] + np.pi))]), -kb, l1, -1)
    cusp = np.array([xc[i[0], i[1], i[2]], yc[i[0], i[1], i[2]], float(wrap_angle(tb[i[0], i[1]]))])
    return [back, ApproachSegment(cusp, k2, l2, 1)]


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
