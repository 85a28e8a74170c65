"""`Simulator`: drive lattice primitives on a terrain in MuJoCo and meter their energy.

Protocol per primitive (`Protocol`): the rover is placed ``run_in_distance`` behind the nominal start pose on
the primitive's arc extended backwards (``Lattice.sample`` with negative s), steering already at the arc's
articulation angle, its wheels just clear of the ground and its axles tilted to the plane fitted under them.
It settles for ``settle`` s with zero set-points, accelerates linearly to the nominal speed in ``accel`` s and
holds it for ``hold`` s (so it reaches the nominal start pose at speed, transients gone). Energy is metered from
the step the pivot crosses the arc's start line to the step it crosses the end line (`arc_progress`), within at
most ``time_margin × length / speed`` s. All control runs inside MuJoCo; Python only writes the per-step
set-points before a batch is rolled out with `mujoco.rollout` (see docs/sim.md).

`Simulator.drive_path` is the closed-loop counterpart for a whole planned path: one drive, a path tracker
(`joulepath.sim.tracking`) updating the set-points every `CONTROL_PERIOD`, the wheels and the steering motor
metered per planned edge, one `PathDriveResult`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from joulepath.lattice import Lattice, wrap_angle
from joulepath.rover import RoverSpec, default_spec
from joulepath.rover.kinematics import articulating_wheel_speeds, articulation_angle, wheel_speeds
from joulepath.rover.mjcf import CTRL_I, CTRL_P, CTRL_STEER, NU, rover_mjcf, sensor_slices
from joulepath.sim import faults, tracking
from joulepath.sim.energy import motor_power
from joulepath.sim.terrain import fill_nans, height, hfield_for
from joulepath.sim.tracking import PreviewTracker, PurePursuit
from joulepath.terrain.heightmap import HeightMap

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
FIRST_STRETCH = 1.04
"""Arc time [× nominal] every drive is simulated for before only the unfinished ones are carried on."""
DROP_CLEARANCE = 0.003
"""Gap [m] left under the lowest wheel when the rover is placed; it drops onto the ground while settling."""
CONTROL_PERIOD = 0.02
"""Period [s] of the path tracker in `Simulator.drive_path` (50 Hz; the servo loops run at every physics step)."""
APPROACH_STEER_RATE = 0.25
"""Rate [rad/s] the approach swings the articulation at rest (a full 1.1 rad swing in ≈ 4 s): at 1 rad/s a
swing cost ≈ 3 × as much (wheel scrub and steering copper loss, measured on flat ground, docs/sim.md)."""
APPROACH_CUSP_MARGIN = 0.3
"""Curvature [1/m] kept in hand on the forward arc after a cusp (`tracking.terminal_approach`), for its
re-planning from the pose the backward arc really reached."""
APPROACH_TOLERANCE = 0.1
"""A drive that ends farther than this [m] from its goal point (and within `APPROACH_RADIUS`) makes a terminal
approach (`Simulator.drive_path`)."""
APPROACH_RADIUS = 1.0
"""Farther than this [m] from the goal the drive ends where the plan does (a receding-horizon stretch)."""
APPROACH_DECEL = 0.4
"""Braking and acceleration [m/s²] of the terminal approach (the per-edge protocol's run-in rate)."""
APPROACH_MIN_SPEED = 0.02
"""Creep speed [m/s] the approach keeps at the start and end of a segment, so it reaches its end line."""


@dataclass(frozen=True)
class Protocol:
    """Timing of one drive [s]: settle with wheels held, linear acceleration, constant-speed hold, then the arc."""

    settle: float = 0.2
    accel: float = 0.5
    hold: float = 0.25
    time_margin: float = 1.25
    """Longest simulated arc time as a multiple of ``length / speed``: room for the longer surface path on slopes
    (1/cos 25° = 1.10) and over bumps; a drive that has not crossed the arc's end line by then is a ``stall``."""

    def run_in_distance(self, speed: float) -> float:
        """Distance [m] the pivot covers before the arc starts (acceleration + hold)."""
        return speed * (0.5 * self.accel + self.hold)


@dataclass
class DriveResult:
    """Outcome of n drives.

    Attributes
    ----------
    energy_consumed, energy_recovered : (n,) float64
        E_c and E_r [J] (≥ 0) over the arc, summed over the four wheel motors.
    status : (n,) object
        ``"ok"`` or the fault name (see `joulepath.sim.faults`).
    end_poses : (n, 3) float64
        Achieved pivot pose (x, y, yaw) when the arc's time is up.
    start_poses : (n, 3) float64
        Achieved pivot pose when metering started (nominally the requested start pose).
    wheel_energy : (n, 4) float64
        Net energy per wheel motor [J] (fl, fr, rl, rr).
    duration : (n,) float64
        Metered time [s], from crossing the arc's start line to crossing its end line.
    steering_energy : (n,) float64 or None
        Net energy of the steering motor over the arc [J] (``spec.steering_motor``, paper eq. 3), reported apart:
        ``energy_consumed`` / ``energy_recovered`` (what datasets and models hold) are the wheel motors' only.
    """

    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    status: np.ndarray
    end_poses: np.ndarray
    start_poses: np.ndarray
    wheel_energy: np.ndarray
    duration: np.ndarray
    steering_energy: np.ndarray | None = None

    @property
    def energy_net(self) -> np.ndarray:
        return self.energy_consumed - self.energy_recovered

    @property
    def ok(self) -> np.ndarray:
        """(n,) bool: samples without a fault."""
        return self.status == faults.OK


@dataclass
class PathDriveResult:
    """One closed-loop drive of a whole planned path (`Simulator.drive_path`).

    Attributes
    ----------
    status : str
        ``"ok"`` when the pivot crossed the last edge's end line, else the first fault's name.
    wheel_consumed, wheel_recovered : (k,) float
        E_c, E_r [J] (≥ 0) of the four wheel motors per planned edge, up to where the drive got (0 beyond).
    steering_consumed, steering_recovered : (k,) float
        The same for the steering motor (``spec.steering_motor``, paper eq. 3).
    goal_miss_m : float
        Horizontal distance [m] from the pivot at the end of the drive (or at the fault) to the goal point.
    cross_track_rms_m, cross_track_max_m : float
        RMS and largest distance [m] of the pivot from the planned chain, sampled every physics step over the
        metered drive (edge 0's start line to the last end line or the fault).
    duration_s : float
        Metered time [s].
    edges_completed : int
        Edges whose end line the pivot crossed.
    edge_end_poses : (k, 3) float
        Pivot pose at each edge's end-line crossing (NaN for edges not completed).
    end_pose : (3,) float
        Pivot pose at the end of the drive (after the terminal approach when there was one).
    approach_consumed, approach_recovered : float
        E_c, E_r [J] (≥ 0) of the terminal approach, wheels and steering motor: braking after the last end line,
        backing up and driving to the goal point (`Simulator.drive_path`). Not part of `energy` (the planned
        edges', what a prediction is compared with); what the battery paid for the whole drive is
        `energy` + `approach_energy`.
    approach_duration_s : float
        Time [s] of the terminal approach.
    approach_segments : int
        Arcs of the terminal approach (0: none, 1: one forward arc, 2: backwards, then forwards).
    """

    status: str
    wheel_consumed: np.ndarray
    wheel_recovered: np.ndarray
    steering_consumed: np.ndarray
    steering_recovered: np.ndarray
    goal_miss_m: float
    cross_track_rms_m: float
    cross_track_max_m: float
    duration_s: float
    edges_completed: int
    edge_end_poses: np.ndarray
    end_pose: np.ndarray
    approach_consumed: float = 0.0
    approach_recovered: float = 0.0
    approach_duration_s: float = 0.0
    approach_segments: int = 0

    @property
    def complete(self) -> bool:
        """Whether the whole path was driven without a fault (only then may its energy be totalled as a path's)."""
        return self.status == faults.OK

    @property
    def per_edge(self) -> np.ndarray:
        """(k,) net energy [J] of each edge, wheels and steering, up to where it was driven."""
        return (self.wheel_consumed + self.steering_consumed) - (self.wheel_recovered + self.steering_recovered)

    @property
    def energy_consumed(self) -> float:
        """E_c [J] over the drive, wheels and steering motor."""
        return float(np.sum(self.wheel_consumed) + np.sum(self.steering_consumed))

    @property
    def energy_recovered(self) -> float:
        """E_r [J] (magnitude) over the drive, wheels and steering motor."""
        return float(np.sum(self.wheel_recovered) + np.sum(self.steering_recovered))

    @property
    def energy(self) -> float:
        """Net energy [J] over the drive, steering included (up to the fault for a faulted drive)."""
        return self.energy_consumed - self.energy_recovered

    @property
    def steering_energy(self) -> float:
        """Net energy [J] of the steering motor over the drive (part of `energy`)."""
        return float(np.sum(self.steering_consumed) - np.sum(self.steering_recovered))

    @property
    def approach_energy(self) -> float:
        """Net energy [J] of the terminal approach (not part of `energy`)."""
        return float(self.approach_consumed - self.approach_recovered)

    def to_json(self) -> dict[str, object]:
        """plan.json's ``"driven"`` record: plain floats (never null), ``per_edge`` a list of floats [J]."""
        return {
            "status": self.status,
            "energy": self.energy,
            "energy_consumed": self.energy_consumed,
            "energy_recovered": self.energy_recovered,
            "per_edge": [float(v) for v in self.per_edge],
            "goal_miss_m": float(self.goal_miss_m),
            "cross_track_rms_m": float(self.cross_track_rms_m),
            "cross_track_max_m": float(self.cross_track_max_m),
            "duration_s": float(self.duration_s),
            "approach_energy": self.approach_energy,
        }


def _footprint() -> np.ndarray:
    """(3, m) unit-radius sample points (x, y, sqrt(1 − x² − y²)) over a wheel sphere's footprint disc."""
    pts = [(0.0, 0.0)]
    for rad, k in ((0.35, 6), (0.7, 10), (0.95, 16)):
        a = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
        pts += list(zip(rad * np.cos(a), rad * np.sin(a), strict=True))
    xy = np.array(pts).T
    return np.vstack([xy, np.sqrt(1.0 - (xy**2).sum(axis=0))])


_FOOTPRINT = _footprint()


def arc_progress(poses: np.ndarray, curvatures: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Arc-length coordinate [m] of points ``xy`` (b, m, 2) along arcs from ``poses`` (b, 3) of ``curvatures`` (b,).

    The coordinate of a point is that of the arc point on the same normal line (for a straight arc: the projection
    on the heading; for a curved one: the angle swept about the arc's centre times the radius), so crossing the
    line through the start pose normal to the heading is ``s = 0`` and crossing the end pose's is ``s = length``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    k = np.asarray(curvatures, dtype=np.float64)[:, None]
    c, sn = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    dx, dy = xy[..., 0] - poses[:, 0:1], xy[..., 1] - poses[:, 1:2]
    along = dx * c + dy * sn
    left = -dx * sn + dy * c
    straight = np.abs(k) < 1e-9
    safe_k = np.where(straight, 1.0, k)
    # Angle swept about the centre (1/|k| to the left for k > 0, to the right for k < 0).
    ang = np.arctan2(along, 1.0 / np.abs(safe_k) - left * np.sign(safe_k))
    return np.where(straight, along, ang / np.abs(safe_k))


def _first_at_least(s: np.ndarray, value: float) -> np.ndarray:
    """(b,) index of the first column of ``s`` (b, m) that is ≥ value, or m where none is."""
    hit = s >= value
    return np.where(hit.any(axis=1), hit.argmax(axis=1), s.shape[1])


def _yaw_of_quat(q: np.ndarray) -> np.ndarray:
    """Heading [rad] of a frame's x axis projected on the horizontal plane; q (..., 4) as (w, x, y, z)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _tilt_cos(q: np.ndarray) -> np.ndarray:
    """z component of a frame's z axis (cos of its tilt from vertical); q (..., 4) as (w, x, y, z)."""
    return 1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2)


class Simulator:
    """MuJoCo rover on one terrain; the model is built once and reused for every batch.

    Parameters
    ----------
    heightmap : HeightMap
        Terrain; NaN cells are filled with their nearest height for the physics and count as off the map.
    spec : RoverSpec, optional
        Defaults to `joulepath.rover.default_spec()`.
    lattice : Lattice, optional
    timestep : float, optional
        Physics (and metering) step [s]; defaults to ``spec.control.timestep`` (1 ms). 2 ms is validated as an
        option (docs/sim.md).
    nthread : int, optional
        Rollout threads (default 2).
    batch_size : int
        Trajectories per `mujoco.rollout` call (bounds memory: about 4.5 MB per trajectory at 1 ms).
    protocol : Protocol, optional
    """

    def __init__(
        self,
        heightmap: HeightMap,
        spec: RoverSpec | None = None,
        lattice: Lattice | None = None,
        timestep: float | None = None,
        nthread: int | None = None,
        batch_size: int = 16,
        protocol: Protocol | None = None,
    ) -> None:
        self.heightmap = heightmap
        self.spec = default_spec() if spec is None else spec
        self.lattice = Lattice() if lattice is None else lattice
        self.timestep = float(self.spec.control.timestep if timestep is None else timestep)
        self.nthread = 2 if nthread is None else int(nthread)
        self.batch_size = int(batch_size)
        self.protocol = Protocol() if protocol is None else protocol
        self.speed = float(self.spec.control.speed)
        self._z = fill_nans(heightmap.z)
        hf, data = hfield_for(heightmap)
        self.model = mujoco.MjModel.from_xml_string(rover_mjcf(self.spec, hf, self.timestep))
        if self.model.nhfield:
            self.model.hfield_data[:] = data
        self._data = [mujoco.MjData(self.model) for _ in range(max(self.nthread, 1))]
        self._scratch = mujoco.MjData(self.model)
        self._rollout = mj_rollout.Rollout(nthread=self.nthread)
        self._sens = sensor_slices()
        self.nstate = mujoco.mj_stateSize(self.model, STATE_SPEC)
        p = self.protocol
        self._n_settle = int(round(p.settle / self.timestep))
        self._n_pre = int(round((p.settle + p.accel + p.hold) / self.timestep))
        self._n_nominal = self.lattice.length / self.speed / self.timestep
        self._n_arc = int(np.ceil(p.time_margin * self._n_nominal))

    # ------------------------------------------------------------------ placement
    def ground_height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear terrain height [m] at (x, y) (...) (NaN cells filled with their nearest height)."""
        return height(self.heightmap, self._z, x, y)

    def initial_states(self, poses: np.ndarray, curvatures: np.ndarray) -> np.ndarray:
        """(n, nstate) MuJoCo full-physics states with the rover resting at pivot poses ``poses`` (n, 3).

        The steering is set to the articulation angle of ``curvatures`` (n,), the axles are tilted to the
        least-squares plane through the ground under the four wheels and the pivot, and the pivot is raised so the
        lowest wheel clears the ground by `DROP_CLEARANCE`.
        """
        g = self.spec.geometry
        a, t, r = 0.5 * g.wheelbase, g.track, g.wheel_radius
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        n = poses.shape[0]
        phi = articulation_angle(curvatures, self.spec)
        yaw_f = poses[:, 2] + 0.5 * phi
        yaw_r = poses[:, 2] - 0.5 * phi
        # Wheel offsets in the planar frame: front wheels turn with the front yaw, rear with the rear yaw.
        local = np.array([[a, 0.5 * t], [a, -0.5 * t], [-a, 0.5 * t], [-a, -0.5 * t]])
        yaws = np.stack([yaw_f, yaw_f, yaw_r, yaw_r], axis=1)
        c, s = np.cos(yaws), np.sin(yaws)
        wx = poses[:, 0:1] + c * local[:, 0] - s * local[:, 1]
        wy = poses[:, 1:2] + s * local[:, 0] + c * local[:, 1]
        px = np.concatenate([wx, poses[:, 0:1]], axis=1)
        py = np.concatenate([wy, poses[:, 1:2]], axis=1)
        pz = self.ground_height(px, py)
        # Plane z = c0 + c1 x + c2 y through the 5 points (relative coordinates for conditioning).
        dx, dy = px - poses[:, 0:1], py - poses[:, 1:2]
        A = np.stack([np.ones_like(dx), dx, dy], axis=2)
        AtA = np.einsum("nki,nkj->nij", A, A)
        Atb = np.einsum("nki,nk->ni", A, pz)
        coef = np.linalg.solve(AtA, Atb[..., None])[..., 0]
        normal = np.stack([-coef[:, 1], -coef[:, 2], np.ones(n)], axis=1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        head = np.stack([np.cos(yaw_f), np.sin(yaw_f), np.zeros(n)], axis=1)
        xb = head - np.sum(head * normal, axis=1, keepdims=True) * normal
        xb /= np.linalg.norm(xb, axis=1, keepdims=True)
        yb = np.cross(normal, xb)
        R = np.stack([xb, yb, normal], axis=2)  # columns = body axes in world
        # Wheel centres relative to the pivot in the tilted frame (rear axle rotated by −φ about body z).
        cphi, sphi = np.cos(-phi), np.sin(-phi)
        off = np.zeros((n, 4, 3))
        off[:, :2, 0], off[:, :2, 1] = a, local[:2, 1]
        off[:, 2:, 0] = cphi[:, None] * (-a) - sphi[:, None] * local[2:, 1]
        off[:, 2:, 1] = sphi[:, None] * (-a) + cphi[:, None] * local[2:, 1]
        world_off = np.einsum("nij,nkj->nki", R, off)
        # Lowest centre height for which each wheel sphere clears the ground over its footprint: a ground point at
        # horizontal distance d and height h needs the centre at h + sqrt(r² − d²) (or more).
        cx = poses[:, 0:1] + world_off[..., 0]
        cy = poses[:, 1:2] + world_off[..., 1]
        fx, fy, lift = _FOOTPRINT[0] * r, _FOOTPRINT[1] * r, _FOOTPRINT[2] * r
        h = self.ground_height(cx[..., None] + fx, cy[..., None] + fy)  # (n, 4, m)
        need = (h + lift).max(axis=2) - world_off[..., 2]
        z_pivot = need.max(axis=1) + DROP_CLEARANCE
        states = np.empty((n, self.nstate))
        d = self._scratch
        quat = np.empty(4)
        for k in range(n):
            mujoco.mj_resetData(self.model, d)
            mujoco.mju_mat2Quat(quat, R[k].ravel())
            d.qpos[0:3] = poses[k, 0], poses[k, 1], z_pivot[k]
            d.qpos[3:7] = quat
            d.qpos[self._qadr("steer")] = phi[k]
            mujoco.mj_getState(self.model, d, states[k], STATE_SPEC)
        return states

    def _qadr(self, joint: str) -> int:
        return int(self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, joint)])

    # ------------------------------------------------------------------ controls
    def _speed_profile(self) -> np.ndarray:
        """(n_pre + n_arc,) fraction of the nominal speed at each step."""
        p, dt = self.protocol, self.timestep
        tk = (np.arange(self._n_pre + self._n_arc) + 0.5) * dt
        return np.clip((tk - p.settle) / max(p.accel, 1e-9), 0.0, 1.0)

    def controls(self, curvatures: np.ndarray) -> np.ndarray:
        """(n, steps, 6) actuator set-points: wheel speeds, their mean (shared integral) and the steering angle."""
        k = np.asarray(curvatures, dtype=np.float64).reshape(-1)
        w = wheel_speeds(k, self.speed, self.spec)  # (n, 4)
        phi = articulation_angle(k, self.spec)
        f = self._speed_profile()
        steps = f.shape[0]
        u = np.empty((k.shape[0], steps, NU))
        u[:, :, CTRL_P] = f[None, :, None] * w[:, None, :]
        u[:, :, CTRL_I] = u[:, :, CTRL_P].mean(axis=2)
        u[:, :, CTRL_STEER] = phi[:, None]
        return u

    # ------------------------------------------------------------------ driving
    def drive(self, poses: np.ndarray, primitives: np.ndarray) -> DriveResult:
        """Drive primitives ``primitives`` (n,) int from nominal start poses ``poses`` (n, 3); see the module doc."""
        poses, primitives = self._check(poses, primitives)
        n = poses.shape[0]
        out = {
            "ec": np.zeros(n), "er": np.zeros(n), "status": np.empty(n, dtype=object),
            "end": np.zeros((n, 3)), "start": np.zeros((n, 3)), "wheel": np.zeros((n, 4)),
            "duration": np.zeros(n), "steer": np.zeros(n),
        }
        for lo in range(0, n, self.batch_size):
            hi = min(n, lo + self.batch_size)
            self._drive_batch(poses[lo:hi], primitives[lo:hi], out, slice(lo, hi))
        return DriveResult(out["ec"], out["er"], out["status"], out["end"], out["start"], out["wheel"],
                           out["duration"], out["steer"])

    def _check(self, poses: np.ndarray, primitives: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Validated (n, 3) float poses and (n,) int primitive ids (ValueError otherwise)."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape == (3,):
            poses = poses[None, :]
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"poses must have shape (n, 3), got {poses.shape}")
        raw = np.asarray(primitives).reshape(-1)
        if raw.size and not np.issubdtype(raw.dtype, np.integer):
            if not np.all(np.isfinite(raw.astype(np.float64))) or np.any(raw != np.round(raw)):
                raise ValueError("primitive ids must be integers")
        prims = raw.astype(np.int64)
        if poses.shape[0] != prims.shape[0]:
            raise ValueError(f"{poses.shape[0]} poses but {prims.shape[0]} primitives")
        if not np.isfinite(poses).all():
            raise ValueError("poses must be finite")
        if prims.size and (prims.min() < 0 or prims.max() >= self.lattice.n):
            raise ValueError(f"primitive ids must lie in [0, {self.lattice.n}), got {prims.min()}…{prims.max()}")
        return poses, prims

    def _drive_batch(self, poses: np.ndarray, primitives: np.ndarray, out: dict, sl: slice) -> None:
        k = self.lattice.curvature(primitives)
        run_in = self.protocol.run_in_distance(self.speed)
        place = self.lattice.sample(poses, primitives, np.array([-run_in]))[:, 0, :]
        x0 = self.initial_states(place, k)
        u = self.controls(k)
        state, sens, valid = self._simulate(x0, u, poses, k)
        self._evaluate(state, sens, valid, poses, primitives, out, sl)

    def _rollout_steps(self, x0: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._rollout.rollout(self.model, self._data, x0, u, control_spec=mujoco.mjtState.mjSTATE_CTRL,
                                     nstep=u.shape[1])

    def _simulate(self, x0: np.ndarray, u: np.ndarray, poses: np.ndarray,
                  k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Roll out in two stretches: all drives up to `FIRST_STRETCH` × the nominal arc time, then only those
        that have not crossed the arc's end line yet, up to ``Protocol.time_margin`` × (saves most of the margin).

        Returns state (b, steps, nstate) and sensors (b, steps, nsens), rows past a drive's ``valid`` (b,) count
        repeating its last row.
        """
        steps = u.shape[1]
        n1 = min(steps, self._n_pre + int(np.ceil(FIRST_STRETCH * self._n_nominal)))
        state, sens = self._rollout_steps(x0, u[:, :n1])
        b = x0.shape[0]
        valid = np.full(b, n1)
        if n1 == steps:
            return state, sens, valid
        with np.errstate(invalid="ignore"):
            s_last = arc_progress(poses, k, sens[:, -1:, self._sens["pivot"]][..., :2])[:, 0]
        healthy = np.isfinite(state[:, -1]).all(axis=1) & np.isfinite(sens[:, -1]).all(axis=1)
        more = healthy & ~(s_last >= self.lattice.length)
        full_state = np.repeat(state[:, -1:], steps, axis=1)
        full_sens = np.repeat(sens[:, -1:], steps, axis=1)
        full_state[:, :n1], full_sens[:, :n1] = state, sens
        if more.any():
            st2, se2 = self._rollout_steps(state[more, -1], u[more, n1:])
            full_state[more, n1:], full_sens[more, n1:] = st2, se2
            valid[more] = steps
        return full_state, full_sens, valid

    def _evaluate(self, state: np.ndarray, sens: np.ndarray, valid: np.ndarray, poses: np.ndarray,
                  primitives: np.ndarray, out: dict, sl: slice, settle: int | None = None) -> None:
        ss = self._sens
        b, steps = sens.shape[0], sens.shape[1]
        k = self.lattice.curvature(primitives)
        with np.errstate(invalid="ignore"):
            s = arc_progress(poses, k, sens[:, :, ss["pivot"]][..., :2])  # (b, steps)
        s = np.where(np.isfinite(s), s, -np.inf)
        s[:, : self._n_settle if settle is None else settle] = -np.inf  # start line counts once the run-in is on
        s[np.arange(steps)[None, :] >= valid[:, None]] = -np.inf
        i0 = _first_at_least(s, 0.0)
        i1 = _first_at_least(s, self.lattice.length)
        reached = i1 < steps
        i0 = np.minimum(i0, valid - 1)
        i1 = np.where(reached, i1, valid - 1)
        idx = np.arange(steps)
        window = (idx[None, :] >= i0[:, None]) & (idx[None, :] < i1[:, None])  # (b, steps)
        p = motor_power(sens[:, :, ss["omega"]], sens[:, :, ss["tau"]], self.spec) * self.timestep
        p = np.where(window[..., None] & np.isfinite(p), p, 0.0)  # (b, steps, 4)
        consumed = np.where(p > 0.0, p, 0.0).sum(axis=(1, 2))
        recovered = -np.where(p < 0.0, p, 0.0).sum(axis=(1, 2))
        ps = motor_power(sens[:, :, ss["steer_omega"]], sens[:, :, ss["steer_tau"]], self.spec,
                         self.spec.steering_motor) * self.timestep
        steer = np.where(window[..., None] & np.isfinite(ps), ps, 0.0).sum(axis=(1, 2))
        rows = np.arange(b)
        start = self._pose_at(sens[rows, i0])
        end = self._pose_at(sens[rows, i1])
        nominal_end = self.lattice.end_poses(poses, primitives)
        status = faults.classify(
            state=state, sens=sens, slices=ss, heightmap=self.heightmap,
            start=start, end=end, nominal_start=poses, nominal_end=nominal_end, completed=reached, valid=valid,
            until=i1,
        )
        out["ec"][sl], out["er"][sl] = consumed, recovered
        out["status"][sl] = status
        out["end"][sl], out["start"][sl], out["wheel"][sl] = end, start, p.sum(axis=1)
        out["duration"][sl] = (i1 - i0) * self.timestep
        out["steer"][sl] = steer

    def _pose_at(self, s: np.ndarray) -> np.ndarray:
        """(b, 3) pivot pose from a sensor row (b, nsensor)."""
        ss = self._sens
        yaw = _yaw_of_quat(s[:, ss["front_quat"]]) - 0.5 * s[:, ss["steer"]][:, 0]
        p = s[:, ss["pivot"]]
        return np.stack([p[:, 0], p[:, 1], wrap_angle(yaw)], axis=1)

    def _pose_from_state(self, x: np.ndarray) -> np.ndarray:
        """(b, 3) pivot pose from full-physics states (b, nstate)."""
        q = x[:, 1:1 + self.model.nq]
        yaw = _yaw_of_quat(q[:, 3:7]) - 0.5 * q[:, self._qadr("steer")]
        return np.stack([q[:, 0], q[:, 1], wrap_angle(yaw)], axis=1)

    def drive_path(self, poses: np.ndarray, primitives: np.ndarray, goal: np.ndarray | None = None,
                   tracker: PreviewTracker | PurePursuit | None = None,
                   control_period: float = CONTROL_PERIOD, record: list | None = None, approach: bool = True
                   ) -> PathDriveResult:
        """Drive a planned chain of arcs in one closed-loop drive and meter it, wheels and steering motor.

        Parameters
        ----------
        poses : (k, 3) or (k+1, 3) float
            Nominal start pose of each edge (a lattice path: edge j+1 starts where edge j ends); a `PlanResult`'s
            (k+1, 3) poses (start, then every edge end) are accepted as they are.
        primitives : (k,) int
        goal : (2,) float, optional
            Goal point (x, y) [m] for ``goal_miss_m``; default the nominal end of the last edge.
        tracker : PreviewTracker or PurePursuit, optional
            Steering law (default ``PreviewTracker()``: curvature feed-forward + feedback, `joulepath.sim.tracking`).
        control_period : float
            The tracker runs every this many seconds [s] (rounded to physics steps); wheel speed and steering
            servo loops run inside MuJoCo at every step.
        record : list, optional
            Receives the sensor rows (nc, nsensordata) of every control period, from the first step on
            (`joulepath.sim.ingest.record_drive` makes drive logs of them).
        approach : bool
            When ``goal`` is given and the last end line is crossed between `APPROACH_TOLERANCE` and
            `APPROACH_RADIUS` from it, finish with a terminal approach (`_approach`): brake to a stop on the
            extended last arc, then drive the shortest manoeuvre of `tracking.terminal_approach` (one forward arc,
            or backwards then forwards) to the goal point, closed-loop, metered apart (``approach_*``).

        Returns
        -------
        PathDriveResult
            The rover is placed and run in before edge 0 as in `drive`, then tracks the chain: every control
            period the pivot is projected on the dense reference (`joulepath.sim.tracking`), the tracker sets the
            articulation set-point, and the wheel set-points are the no-skid
            speeds of the *measured* articulation (so a steering swing never makes the wheels fight). Edge j is
            metered from the step the pivot crosses its start line to the step it crosses its end line (as in
            `drive`). The drive stops at the first fault (`faults.classify_rows`) and reports it, with the energy
            up to the fault; the edges never reached carry 0 J.
        """
        poses = np.asarray(poses, dtype=np.float64)
        prims_raw = np.asarray(primitives).reshape(-1)
        if poses.ndim == 2 and poses.shape[0] == prims_raw.shape[0] + 1:
            poses = poses[:-1]
        poses, prims = self._check(poses, prims_raw)
        kk = poses.shape[0]
        if kk == 0:
            raise ValueError("drive_path needs at least one edge")
        tracker = PreviewTracker() if tracker is None else tracker
        lat, spec, dt, ss = self.lattice, self.spec, self.timestep, self._sens
        length = lat.length
        k = lat.curvature(prims)
        nominal_end = lat.end_poses(poses[-1:], prims[-1:])[0]
        goal_xy = nominal_end[:2] if goal is None else np.asarray(goal, dtype=np.float64).reshape(-1)[:2]
        run_in = self.protocol.run_in_distance(self.speed)
        ref = tracking.reference(poses, prims, lat, before=run_in + 0.05, after=0.5,
                                 smoothing=0.5 * spec.geometry.wheelbase)
        place = lat.sample(poses[:1], prims[:1], np.array([-run_in]))[:, 0, :]
        x0 = self.initial_states(place, k[:1])[0]
        m, d = self.model, mujoco.MjData(self.model)
        mujoco.mj_setState(m, d, x0, STATE_SPEC)
        mujoco.mj_forward(m, d)
        half_wb = 0.5 * spec.geometry.wheelbase
        phi0 = float(articulation_angle(k[0], spec))
        profile = self._speed_profile()[: self._n_pre]
        n_edge = self.protocol.time_margin * self._n_nominal  # steps allowed per edge
        nc = max(1, int(round(control_period / dt)))
        max_steps = self._n_pre + int(np.ceil(kk * n_edge)) + nc
        wheel = np.zeros((2, kk))  # E_c, E_r of the wheel motors per edge [J]
        steer = np.zeros((2, kk))  # the same for the steering motor
        edge_end = np.full((kk, 3), np.nan)
        errors: list[np.ndarray] = []
        j, t0, t_edge, t_end = -1, 0, 0, 0  # current edge (−1 = run-in), steps at start / edge start / end
        hint, status, step = 0, faults.OK, 0
        buf = np.empty((nc, m.nsensordata))
        last = d.sensordata.copy()
        last_finite = last
        while True:
            pose = self._pose_at(last[None])[0]
            idx, s_now, cr = tracking.project(ref, last[None, ss["pivot"]][:, :2], hint)
            hint = int(idx[0])
            phi_meas = float(last[ss["steer"]][0])
            phi = (tracker.steer(ref, pose, float(s_now[0]), float(cr[0]), phi_meas, half_wb)
                   if step >= self._n_settle else phi0)
            w = articulating_wheel_speeds(phi_meas, float(last[ss["steer_omega"]][0]), self.speed, spec)[0]
            f = profile[step:step + nc] if step < self._n_pre else np.ones(0)
            f = np.concatenate([f, np.ones(nc - f.shape[0])])
            for t in range(nc):
                d.ctrl[CTRL_P] = f[t] * w
                d.ctrl[CTRL_I] = f[t] * w.mean()
                d.ctrl[CTRL_STEER] = phi
                mujoco.mj_step(m, d)
                buf[t] = d.sensordata
            rows = buf
            if record is not None:
                record.append(rows.copy())
            last = rows[-1].copy()
            if np.isfinite(last).all():
                last_finite = last
            # Split the stretch's rows between edges at the start / end line crossings.
            metered = np.zeros(nc, dtype=bool)
            edge_of = np.full(nc, -1)
            r0, finished = 0, False
            with np.errstate(invalid="ignore"):
                while r0 < nc:
                    jj = max(j, 0)
                    sj = arc_progress(poses[jj:jj + 1], k[jj:jj + 1], rows[None, r0:, ss["pivot"]][..., :2])[0]
                    if j < 0:
                        ok_rows = np.arange(r0, nc) + step >= self._n_settle
                        hit = np.flatnonzero((sj >= 0.0) & ok_rows)
                        if not hit.size:
                            break
                        r0 += int(hit[0])
                        j, t0, t_edge = 0, step + r0, step + r0
                        continue
                    hit = np.flatnonzero(sj >= length)
                    r1 = r0 + int(hit[0]) if hit.size else nc
                    metered[r0:r1], edge_of[r0:r1] = True, j
                    if not hit.size:
                        break
                    edge_end[j] = self._pose_at(rows[r1:r1 + 1])[0]
                    j, t_edge, r0 = j + 1, step + r1, r1
                    if j == kk:
                        finished, t_end = True, step + r1
                        break
            if metered.any():
                for motor, tot, om, tau in ((None, wheel, "omega", "tau"),
                                            (spec.steering_motor, steer, "steer_omega", "steer_tau")):
                    e = motor_power(rows[metered, ss[om]], rows[metered, ss[tau]], spec, motor) * dt
                    e = np.where(np.isfinite(e), e, 0.0)
                    np.add.at(tot[0], edge_of[metered], np.where(e > 0.0, e, 0.0).sum(axis=1))
                    np.add.at(tot[1], edge_of[metered], -np.where(e < 0.0, e, 0.0).sum(axis=1))
            counted = (np.arange(nc) + step) >= self._n_settle
            with np.errstate(invalid="ignore"):
                ridx, _, cross = tracking.project(ref, rows[counted, ss["pivot"]][:, :2], hint)
                yaw = self._pose_at(rows[counted])[:, 2]
                dyaw = tracking.heading_error(ref, ridx, yaw)
            if metered.any():
                errors.append(cross[metered[counted]])
            step += nc
            overdue = (j < 0 and step > self._n_pre + n_edge) or (0 <= j < kk and step - t_edge > n_edge)
            qstate = np.concatenate([d.qpos, d.qvel, d.act])
            status = faults.classify_rows(sens=rows, qstate=qstate, slices=ss, heightmap=self.heightmap,
                                          cross_track=cross, heading_error=dyaw, overdue=overdue and not finished)
            if status != faults.OK or finished or step >= max_steps:
                if status == faults.OK and not finished:
                    status = faults.STALL
                if not finished:
                    t_end = step
                break
        r_end = min(max(t_end - (step - nc), 0), nc - 1)
        end_row = rows[r_end] if finished else last_finite
        end_pose = self._pose_at(end_row[None])[0]  # a diverged drive: where it last had a finite state
        err = np.concatenate(errors) if errors else np.zeros(1)
        err = err[np.isfinite(err)] if np.isfinite(err).any() else np.zeros(1)
        miss = float(np.hypot(*(end_pose[:2] - goal_xy)))
        appr = np.zeros(2)
        appr_steps, appr_segments = 0, 0
        if (approach and goal is not None and finished and status == faults.OK
                and APPROACH_TOLERANCE < miss <= APPROACH_RADIUS):
            appr += self._row_energy(rows[r_end:])  # past the last end line: the approach's
            status, end_pose, appr_steps, appr_segments = self._approach(d, ref, tracker, goal_xy, nc, appr,
                                                                         record)
            appr_steps += nc - r_end
            miss = float(np.hypot(*(end_pose[:2] - goal_xy)))
        return PathDriveResult(
            status=str(status),
            wheel_consumed=wheel[0], wheel_recovered=wheel[1],
            steering_consumed=steer[0], steering_recovered=steer[1],
            goal_miss_m=miss,
            cross_track_rms_m=float(np.sqrt(np.mean(err**2))), cross_track_max_m=float(np.abs(err).max()),
            duration_s=float((t_end - t0) * dt) if j >= 0 else 0.0,
            edges_completed=int(max(j, 0)) if not finished else kk,
            edge_end_poses=edge_end, end_pose=end_pose,
            approach_consumed=float(appr[0]), approach_recovered=float(appr[1]),
            approach_duration_s=float(appr_steps * dt), approach_segments=int(appr_segments),
        )

    def _row_energy(self, rows: np.ndarray) -> np.ndarray:
        """(2,) E_c, E_r [J] (≥ 0) of sensor rows (steps, nsensordata): four wheel motors and the steering motor."""
        ss, spec = self._sens, self.spec
        out = np.zeros(2)
        for motor, om, tau in ((None, "omega", "tau"), (spec.steering_motor, "steer_omega", "steer_tau")):
            e = motor_power(rows[:, ss[om]], rows[:, ss[tau]], spec, motor) * self.timestep
            e = np.where(np.isfinite(e), e, 0.0)
            out += np.where(e > 0.0, e, 0.0).sum(), -np.where(e < 0.0, e, 0.0).sum()
        return out

    def _approach(self, d: mujoco.MjData, ref: tracking.Reference, tracker: PreviewTracker | PurePursuit,
                  goal_xy: np.ndarray, nc: int, energy: np.ndarray, record: list | None
                  ) -> tuple[str, np.ndarray, int, int]:
        """Terminal approach of `drive_path` from the state ``d`` just past the last end line: brake at
        `APPROACH_DECEL` on the planned reference ``ref`` (extended past its end), plan
        `tracking.terminal_approach` from the pose where the rover stopped, and drive each of its arcs: steer to
        the arc's articulation at rest, accelerate and brake at `APPROACH_DECEL` (never below
        `APPROACH_MIN_SPEED`) so it stops on the arc's end line; backwards arcs are tracked in their travel frame
        (heading + π, articulation −φ: the rover is symmetric front to back). Every row is metered into
        ``energy`` (2,) [J] (E_c, E_r, added to in place) and checked for faults as in `drive_path` (a segment's
        time is up after 3 × its nominal time + 3 s: ``stall``).

        Returns
        -------
        status : str
        end_pose : (3,) float
            Pivot pose when the last arc's end line was crossed (or at the fault, or where braking stopped).
        steps : int
            Physics steps simulated.
        segments : int
            Arcs begun (0, 1 or 2).
        """
        m, spec, dt, ss = self.model, self.spec, self.timestep, self._sens
        a = 0.5 * spec.geometry.wheelbase
        steps = 0
        last = d.sensordata.copy()

        def period(phi_cmd: float, speed: float, path: tracking.Reference, flip: bool, hint: int,
                   overdue: bool) -> tuple[np.ndarray, str, int]:
            """One control period at articulation set-point ``phi_cmd`` [rad], pivot speed ``speed`` [m/s]."""
            nonlocal steps, last
            phi_meas, rate = float(last[ss["steer"]][0]), float(last[ss["steer_omega"]][0])
            w = articulating_wheel_speeds(phi_meas, rate, speed, spec)[0]
            rows = np.empty((nc, m.nsensordata))
            for r in range(nc):
                d.ctrl[CTRL_P] = w
                d.ctrl[CTRL_I] = w.mean()
                d.ctrl[CTRL_STEER] = phi_cmd
                mujoco.mj_step(m, d)
                rows[r] = d.sensordata
            steps += nc
            if record is not None:
                record.append(rows.copy())
            last = rows[-1].copy()
            energy[:] += self._row_energy(rows)
            with np.errstate(invalid="ignore"):
                ridx, _, cross = tracking.project(path, rows[:, ss["pivot"]][:, :2], hint)
                yaw = self._pose_at(rows)[:, 2] + (np.pi if flip else 0.0)
                dyaw = tracking.heading_error(path, ridx, yaw)
            qstate = np.concatenate([d.qpos, d.qvel, d.act])
            st = faults.classify_rows(sens=rows, qstate=qstate, slices=ss, heightmap=self.heightmap,
                                      cross_track=cross, heading_error=dyaw, overdue=overdue)
            return rows, st, int(ridx[-1]) if ridx.size else hint

        def travel_pose(flip: bool) -> np.ndarray:
            p = self._pose_at(last[None])[0]
            if flip:
                p[2] = wrap_angle(p[2] + np.pi)
            return p

        # Brake on the planned reference (its extension past the last end line).
        hint = max(int(np.searchsorted(ref.s, ref.total)) - 40, 0)
        v = self.speed
        while v > 0.0:
            v = max(v - APPROACH_DECEL * nc * dt, 0.0)
            pose = travel_pose(False)
            idx, s_now, cr = tracking.project(ref, pose[None, :2], hint)
            phi = tracker.steer(ref, pose, float(s_now[0]), float(cr[0]), float(last[ss["steer"]][0]), a)
            _, st, hint = period(phi, v, ref, False, int(idx[0]), False)
            if st != faults.OK:
                return st, travel_pose(False), steps, 0

        def swing(phi_body: float, path: tracking.Reference, flip: bool) -> str:
            """Swing the articulation at rest to ``phi_body`` [rad], rate-limited, and let it settle."""
            phi_set = float(last[ss["steer"]][0])
            n_swing = int(np.ceil((abs(phi_body - phi_set) / APPROACH_STEER_RATE + 1.0) / (nc * dt)))
            for _ in range(n_swing):
                if (abs(float(last[ss["steer"]][0]) - phi_body) < 0.02
                        and abs(float(last[ss["steer_omega"]][0])) < 0.05):
                    break
                phi_set += float(np.clip(phi_body - phi_set, -APPROACH_STEER_RATE * nc * dt,
                                         APPROACH_STEER_RATE * nc * dt))
                st = period(phi_set, 0.0, path, flip, 0, False)[1]
                if st != faults.OK:
                    return st
            return faults.OK

        n_segments = 0
        end_pose = travel_pose(False)
        while n_segments < 2:  # re-planned at the cusp, from the pose reached: at most back, then forwards
            # A swing at rest shifts the pivot sideways (`tracking.swing_shift`): planned for, then the arc is
            # driven from where the swing really left the pivot.
            phi_meas = float(last[ss["steer"]][0])
            plan = tracking.terminal_approach(travel_pose(False), goal_xy, reverse=n_segments == 0,
                                              cusp_margin=APPROACH_CUSP_MARGIN, articulation=phi_meas,
                                              half_wheelbase=a)
            if not plan:
                break
            seg = plan[0]
            flip = seg.direction < 0
            phi_t = float(2.0 * np.arcsin(np.clip(a * seg.curvature, -1.0, 1.0)))
            phi_body = -phi_t if flip else phi_t
            path = tracking.arc_reference(seg.start, seg.curvature, seg.length, before=0.3, after=0.5, smoothing=a)
            st = swing(phi_body, path, flip)
            if st != faults.OK:
                return st, travel_pose(False), steps, n_segments
            seg = tracking.ApproachSegment(travel_pose(flip), seg.curvature, seg.length, seg.direction)
            path = tracking.arc_reference(seg.start, seg.curvature, seg.length, before=0.3, after=0.5, smoothing=a)
            n_segments += 1
            hint, t_seg = 0, 0
            limit = 3.0 * seg.length / self.speed + 3.0
            while True:
                pose = travel_pose(flip)
                idx, s_now, cr = tracking.project(path, pose[None, :2], hint)
                s_here = float(s_now[0])
                phi_t_meas = float(last[ss["steer"]][0]) * (-1.0 if flip else 1.0)
                cmd = tracker.steer(path, pose, s_here, float(cr[0]), phi_t_meas, a)
                rem = seg.length - s_here
                v = min(self.speed, np.sqrt(2.0 * APPROACH_DECEL * max(rem, 0.0)),
                        np.sqrt(2.0 * APPROACH_DECEL * max(s_here, 0.0)) + APPROACH_MIN_SPEED)
                v = max(v, APPROACH_MIN_SPEED)
                t_seg += nc
                rows, st, hint = period(-cmd if flip else cmd, -v if flip else v, path, flip, int(idx[0]),
                                        t_seg * dt > limit)
                with np.errstate(invalid="ignore"):
                    prog = arc_progress(seg.start[None], np.array([seg.curvature]),
                                        rows[None, :, ss["pivot"]][..., :2])[0]
                hit = np.flatnonzero(prog >= seg.length)
                if hit.size and st == faults.OK:
                    end_pose = self._pose_at(rows[hit[0]:hit[0] + 1])[0]
                    break
                if st != faults.OK:
                    return st, travel_pose(False), steps, n_segments
            if seg.direction > 0:
                break
        return faults.OK, end_pose, steps, n_segments

    def close(self) -> None:
        """Stop the rollout thread pool."""
        if self._rollout is not None:
            self._rollout.close()
            self._rollout = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown: nothing left to release
            pass

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
