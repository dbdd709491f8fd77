"""What a walk on the ground did, measured from the sim's physics (ground truth: for tests,
reports and demos only, never for a controller).

:class:`GroundTruthLog` hooks the sim node's physics step and keeps, after every step, the
pelvis's pose, each foot's contact wrench and sole pose, and which other links touch the
ground. :func:`walk_metrics` turns that into the walk's figures: steps, distance, falls,
slip, the ZMP's margin in the support polygon.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from lower_body_control.walking.stabilizer import TouchdownDetector
from lower_body_msgs_py.joints import LEGS

#: A fall: the pelvis below this fraction of its standing height.
FALL_HEIGHT_FRACTION = 0.8
#: A foot carries weight (slip and support polygon) above this vertical force [N].
LOADED_N = 50.0
#: A touchdown is a step if the foot was off the ground this long before it [s] (the
#: planned flight is 0.32 s): shorter lift-offs are bounces, or the lift after a swing sole
#: touched the ground early (a scuff).
MIN_FLIGHT_S = 0.2
#: A contact this long [s] is a stance (its slip counts); shorter ones are scuffs.
MIN_STANCE_S = 0.1
#: The path length averages the pelvis over this window [s], the gait period (0.8 s):
#: that takes out the lateral sway, which goes once each way per gait period.
PATH_WINDOW_S = 0.8


@dataclass
class GroundTruthLog:
    """Per sim step: time [s], pelvis position (3), pitch, roll and yaw [rad] (ZYX: yaw
    about the world's z, the heading, unwrapped) and orientation, the joints' positions
    [rad] (in ``joint_names`` order), each foot's wrench in
    its sole frame (force, torque about the sole centre), sole centre and corners in the
    world, the links other than the feet touching the ground, the sim's push on the pelvis
    over the step (N, world) and, with ``com=True``, the whole robot's centre-of-mass
    velocity (m/s, world)."""

    dt_s: float
    standing_height_m: float = math.nan
    t_s: list = field(default_factory=list)
    pelvis: list = field(default_factory=list)
    pitch: list = field(default_factory=list)
    roll: list = field(default_factory=list)
    yaw: list = field(default_factory=list)
    orientation: list = field(default_factory=list)  # the pelvis's quaternion (x, y, z, w)
    q: list = field(default_factory=list)  # joint positions [rad], ``joint_names`` order
    force: dict = field(default_factory=lambda: {s: [] for s in LEGS})
    torque: dict = field(default_factory=lambda: {s: [] for s in LEGS})
    sole_center: dict = field(default_factory=lambda: {s: [] for s in LEGS})
    sole_rotation: dict = field(default_factory=lambda: {s: [] for s in LEGS})
    corners: dict = field(default_factory=lambda: {s: [] for s in LEGS})
    other_contacts: list = field(default_factory=list)  # (t, pybullet link index)
    push: list = field(default_factory=list)
    com_velocity: list = field(default_factory=list)
    mass_kg: float = math.nan
    joint_names: tuple = ()  # the robot's joints (the order of ``q``)
    urdf: str = ''  # the robot's URDF (the filmstrip renders it)
    link_names: dict = field(default_factory=dict)  # pybullet link index -> URDF link name

    @classmethod
    def attach(cls, sim_node, com: bool = False) -> GroundTruthLog:
        """Record every step of ``sim_node``'s ground physics from now on (``com``: the
        centre-of-mass velocity too, from every link's)."""
        physics = sim_node.physics
        log = cls(physics.dt_s, physics.standing_height_m, mass_kg=physics.total_mass_kg(),
                  joint_names=tuple(physics.joint_names), urdf=str(physics.source_urdf))
        step = physics.step
        feet = set(physics._foot_index.values())
        links = list(range(physics._p.getNumJoints(physics._body,
                                                   physicsClientId=physics._client)))
        p, body, cid = physics._p, physics._body, physics._client
        log.link_names = {-1: p.getBodyInfo(body, physicsClientId=cid)[0].decode(), **{
            i: p.getJointInfo(body, i, physicsClientId=cid)[12].decode() for i in links}}

        def recording_step(torque):
            result = step(torque)
            log._record(physics, feet)
            if com:
                log.com_velocity.append(_com_velocity(physics, links))
            return result
        physics.step = recording_step
        return log

    def _record(self, physics, feet) -> None:
        p, cid = physics._p, physics._client
        self.t_s.append(len(self.t_s) * self.dt_s + self.dt_s)
        s = physics.base_state()
        self.pelvis.append(s.position.copy())
        r = s.rotation
        self.pitch.append(math.atan2(-r[2, 0], r[2, 2]))
        self.roll.append(math.atan2(r[2, 1], r[2, 2]))
        yaw = math.atan2(r[1, 0], r[0, 0])
        if self.yaw:  # unwrapped: a turn may pass ±π
            yaw = self.yaw[-1] + math.remainder(yaw - self.yaw[-1], 2 * math.pi)
        self.yaw.append(yaw)
        self.orientation.append(np.array(s.orientation, dtype=float))
        self.q.append(np.array(physics.read()[0], dtype=float))
        for side in LEGS:
            w = physics.foot_wrench(side)
            self.force[side].append(w.force)
            self.torque[side].append(w.torque)
            origin, rot = physics._link_frame(physics._foot_index[side])
            sole = physics.soles[side]
            self.sole_center[side].append(origin + rot @ np.array(sole.center))
            self.sole_rotation[side].append(rot)
            self.corners[side].append([origin + rot @ np.array(c) for c in sole.corners()])
        for c in p.getContactPoints(bodyA=physics._body, bodyB=physics._ground,
                                    physicsClientId=cid):
            if c[3] not in feet:
                self.other_contacts.append((self.t_s[-1], c[3]))
        self.push.append(np.array(physics.push_force_n, dtype=float))


def _com_velocity(physics, links) -> np.ndarray:
    """Σ m_i v_i / Σ m_i over the pybullet body's links (each link's centre-of-mass
    velocity; the base's too, if it moves)."""
    p, cid, body = physics._p, physics._client, physics._body
    momentum, mass = np.zeros(3), 0.0
    for k, s in zip(links, p.getLinkStates(body, links, computeLinkVelocity=1,
                                          physicsClientId=cid), strict=True):
        m = p.getDynamicsInfo(body, k, physicsClientId=cid)[0]
        momentum += m * np.array(s[6])
        mass += m
    m_base = p.getDynamicsInfo(body, -1, physicsClientId=cid)[0]
    if physics.base == 'floating':
        momentum += m_base * np.array(p.getBaseVelocity(body, physicsClientId=cid)[0])
        mass += m_base
    return momentum / mass


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull (counter-clockwise) of 2-D points (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.round(points, 12)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    lower, upper = [], []
    for pt in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], pt) <= 0:
            lower.pop()
        lower.append(pt)
    for pt in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], pt) <= 0:
            upper.pop()
        upper.append(pt)
    return np.array(lower[:-1] + upper[:-1])


def polygon_margin(point: np.ndarray, hull: np.ndarray) -> float:
    """Signed distance [m] of ``point`` to the edges of the convex polygon ``hull``
    (counter-clockwise): positive inside."""
    margin = math.inf
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        edge = b - a
        normal = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)  # inward (CCW)
        margin = min(margin, float(np.dot(point - a, normal)))
    return margin


@dataclass(frozen=True)
class WalkMetrics:
    """A ground walk's figures (see :func:`walk_metrics`)."""

    steps: int                  # landings of either foot after a flight (MIN_FLIGHT_S)
    distance_m: float           # pelvis x, end minus start
    duration_s: float
    fell: bool
    fall_reason: str
    min_height_fraction: float  # lowest pelvis height / standing height
    max_pitch_rad: float
    max_slip_m: float           # worst sole-centre drift over one stance (loaded)
    #   (from each touchdown, bounces included, to its lift-off)
    slip_per_step_m: list
    zmp_margin_m: float         # smallest margin of the ZMP in the support polygon (2-D)
    zmp_margin_x_m: float       # the same along x only (the sagittal plane)
    zmp_margin_single_m: float  # smallest 2-D margin in single support (one foot loaded)
    touchdowns_s: dict          # side -> landing times
    scuffs: int                 # other touchdowns: bounces, a swing sole touching early
    zmp_t_s: np.ndarray = field(repr=False, default=None)
    zmp_margins_m: np.ndarray = field(repr=False, default=None)
    zmp_margins_x_m: np.ndarray = field(repr=False, default=None)

    step_speed_m_s: float = math.nan  # the pelvis's mean speed from the first landing to the last
    path_m: float = math.nan          # the pelvis's horizontal path length, sway averaged out
    max_roll_rad: float = math.nan

    @property
    def speed_m_s(self) -> float:
        """The mean speed over the whole run (the start hold and the settle included)."""
        return self.distance_m / self.duration_s


def measured_zmp_world(log: GroundTruthLog, k: int) -> tuple[np.ndarray | None, list[str]]:
    """The ZMP (x, y) of step ``k`` from the feet's wrenches (each CoP to the world, weighted
    by its vertical force) and the loaded feet."""
    total, acc, loaded = 0.0, np.zeros(2), []
    for side in LEGS:
        f, tq = log.force[side][k], log.torque[side][k]
        if f[2] < LOADED_N:
            continue
        rot, center = log.sole_rotation[side][k], log.sole_center[side][k]
        cop = center + rot @ np.array([-tq[1] / f[2], tq[0] / f[2], 0.0])
        fz = float((rot @ f)[2])
        acc += fz * cop[:2]
        total += fz
        loaded.append(side)
    return (acc / total if total > 0 else None), loaded


def walk_metrics(log: GroundTruthLog, start_s: float = 0.0) -> WalkMetrics:
    """The figures of the walk in ``log`` from ``start_s`` on (the sim's time)."""
    t = np.array(log.t_s)
    pelvis = np.array(log.pelvis)
    pitch = np.array(log.pitch)
    first = int(np.searchsorted(t, start_s))
    h0 = log.standing_height_m
    low = float(pelvis[first:, 2].min() / h0)
    reason = ''
    if low < FALL_HEIGHT_FRACTION:
        k = first + int(np.argmax(pelvis[first:, 2] < FALL_HEIGHT_FRACTION * h0))
        reason = f'pelvis below {FALL_HEIGHT_FRACTION:.0%} of standing at {t[k]:.3f} s'
    others = [(tc, link) for tc, link in log.other_contacts if tc >= start_s]
    if others:
        reason += ('; ' if reason else '') + \
            f'{log.link_names.get(others[0][1], f"link {others[0][1]}")} touched the ground ' \
            f'at {others[0][0]:.3f} s'
    touchdowns, slips, scuffs = {}, [], 0
    for side in LEGS:
        det = TouchdownDetector()
        fz = np.array(log.force[side])[:, 2]
        center = np.array(log.sole_center[side])
        anchor, lifted, worst, landings = None, -math.inf, 0.0, []
        for k in range(len(t)):
            event = det.update(t[k], fz[k])
            if event == 'touchdown':
                if t[k] - lifted >= MIN_FLIGHT_S:
                    landings.append(float(t[k]))
                anchor, worst, since = center[k, :2], 0.0, t[k]
            elif event == 'liftoff':
                if anchor is not None and t[k] - since >= MIN_STANCE_S and t[k] > start_s:
                    slips.append(worst)
                lifted, anchor = t[k], None
            if anchor is not None and fz[k] >= LOADED_N:
                worst = max(worst, float(np.linalg.norm(center[k, :2] - anchor)))
        if anchor is not None and t[-1] - since >= MIN_STANCE_S:
            slips.append(worst)
        touchdowns[side] = [x for x in landings if x > start_s]
        scuffs += len([x for x in det.touchdowns_s if x > start_s]) - len(touchdowns[side])
    margin, margin_x, single = math.inf, math.inf, math.inf
    zmp_t, margins, margins_x = [], [], []
    for k in range(first, len(t)):
        zmp, loaded = measured_zmp_world(log, k)
        if zmp is None:
            continue
        pts = np.array([c[:2] for side in loaded for c in log.corners[side][k]])
        m = polygon_margin(zmp, _convex_hull(pts))
        zmp_t.append(t[k])
        margins.append(m)
        margin = min(margin, m)
        if len(loaded) == 1:
            single = min(single, m)
        xs = pts[:, 0]
        margins_x.append(float(min(zmp[0] - xs.min(), xs.max() - zmp[0])))
        margin_x = min(margin_x, margins_x[-1])
    landed = sorted(x for side in LEGS for x in touchdowns[side])
    step_speed = math.nan
    if len(landed) >= 2:
        a, b = (int(np.searchsorted(t, x)) for x in (landed[0], landed[-1]))
        step_speed = float((pelvis[b, 0] - pelvis[a, 0]) / (t[b] - t[a]))
    return WalkMetrics(
        steps=sum(len(v) for v in touchdowns.values()),
        distance_m=float(pelvis[-1, 0] - pelvis[first, 0]), duration_s=float(t[-1] - t[first]),
        fell=bool(reason), fall_reason=reason, min_height_fraction=low,
        max_pitch_rad=float(np.abs(pitch[first:]).max()),
        max_slip_m=max(slips) if slips else 0.0, slip_per_step_m=slips,
        zmp_margin_m=margin, zmp_margin_x_m=margin_x, zmp_margin_single_m=single,
        touchdowns_s=touchdowns, scuffs=scuffs, zmp_t_s=np.array(zmp_t),
        zmp_margins_m=np.array(margins), zmp_margins_x_m=np.array(margins_x),
        step_speed_m_s=step_speed,
        path_m=_path_length(pelvis[first:, :2], round(PATH_WINDOW_S / log.dt_s)),
        max_roll_rad=float(np.abs(np.array(log.roll)[first:]).max()))


def _path_length(xy: np.ndarray, window: int) -> float:
    """The length [m] of a horizontal path averaged over ``window`` samples (a moving
    mean: :data:`PATH_WINDOW_S`), taken every 10 samples."""
    if len(xy) < window + 1:
        return 0.0
    kernel = np.ones(window) / window
    mean = np.column_stack([np.convolve(xy[:, i], kernel, mode='valid') for i in range(2)])
    return float(np.linalg.norm(np.diff(mean[::10], axis=0), axis=1).sum())


def heading_change(log: GroundTruthLog, start_s: float, end_s: float) -> float:
    """The pelvis's change of heading [rad] from ``start_s`` to ``end_s`` (sim time)."""
    t = np.array(log.t_s)
    a, b = (min(int(np.searchsorted(t, x)), len(t) - 1) for x in (start_s, end_s))
    return float(log.yaw[b] - log.yaw[a])
