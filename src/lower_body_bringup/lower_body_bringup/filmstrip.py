"""A walk's filmstrip: side views of the robot every ``period_s``, tiled into one PNG.

pybullet renders without a display: a DIRECT client of its own (not the sim's) loads the
URDF, is set to each recorded pose (the pelvis's pose in the world and the joints'
positions, :class:`lower_body_bringup.ground_truth.GroundTruthLog`) and renders it with
``getCameraImage`` and the TinyRenderer. The camera looks at the robot from its right side
(along +y), following the pelvis in x, so the robot walks to the right of each frame; marks
on the ground every 0.25 m show the progress.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lower_body_description import base as description
from lower_body_description.paths import urdf_path
from lower_body_msgs_py.joints import ALL_JOINTS

#: Ground marks every this many metres along x.
MARK_SPACING_M = 0.25


@dataclass(frozen=True)
class SideCamera:
    """A perspective camera ``distance_m`` to the robot's right (at y = −distance), aimed
    horizontally at (x, 0, ``target_height_m``): image right is +x, up is +z."""

    width_px: int = 160
    height_px: int = 200
    distance_m: float = 2.6
    fov_deg: float = 30.0
    target_height_m: float = 0.42

    def view(self, target_x_m: float) -> list[float]:
        """pybullet's view matrix (column-major, 16) aimed at ``target_x_m``."""
        import pybullet as p
        target = [target_x_m, 0.0, self.target_height_m]
        eye = [target_x_m, -self.distance_m, self.target_height_m]
        return p.computeViewMatrix(eye, target, [0.0, 0.0, 1.0])

    def projection(self) -> list[float]:
        """pybullet's projection matrix (column-major, 16)."""
        import pybullet as p
        return p.computeProjectionMatrixFOV(self.fov_deg, self.width_px / self.height_px,
                                            0.05, 20.0)

    def project(self, points_world: np.ndarray, target_x_m: float) -> np.ndarray:
        """Pixel (column, row) of each world point (n, 3): the OpenGL projection of the view
        and projection matrices, row 0 at the image's top."""
        view = np.array(self.view(target_x_m)).reshape(4, 4).T  # column-major
        proj = np.array(self.projection()).reshape(4, 4).T
        pts = np.hstack([np.asarray(points_world, float), np.ones((len(points_world), 1))])
        clip = (proj @ view @ pts.T).T
        ndc = clip[:, :3] / clip[:, 3:4]
        cols = (ndc[:, 0] + 1.0) * 0.5 * self.width_px
        rows = (1.0 - ndc[:, 1]) * 0.5 * self.height_px
        return np.column_stack([cols, rows])


class RobotRenderer:
    """The URDF (default: the paper robot's) in a DIRECT pybullet client of its own, with a
    ground, posed and rendered; ``joints``: the names of :meth:`set_pose`'s positions."""

    def __init__(self, camera: SideCamera | None = None, urdf: str | Path | None = None,
                 joints: tuple[str, ...] = ALL_JOINTS, ground_length_m: float = 30.0):
        import pybullet as p
        self._p = p
        self.camera = camera or SideCamera()
        self._client = p.connect(p.DIRECT)
        cid = self._client
        source = Path(urdf or urdf_path())
        self._body = p.loadURDF(str(source), useFixedBase=False,
                                flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        self._base_com = np.array(p.getDynamicsInfo(self._body, -1, physicsClientId=cid)[3])
        index = {p.getJointInfo(self._body, k, physicsClientId=cid)[1].decode(): k
                 for k in range(p.getNumJoints(self._body, physicsClientId=cid))}
        child = {p.getJointInfo(self._body, k, physicsClientId=cid)[12].decode(): k
                 for k in range(p.getNumJoints(self._body, physicsClientId=cid))}
        self._joints = [index[j] for j in joints]
        #: side -> the foot's pybullet link index (as :meth:`render`'s link map)
        self.feet = {side: child[link] for side, link in description.FEET.items()}
        self._soles = {side: description.sole(side, source) for side in description.FEET}
        half = ground_length_m / 2
        ground = p.createVisualShape(p.GEOM_BOX, halfExtents=[half, 1.5, 0.005],
                                     rgbaColor=[0.72, 0.70, 0.64, 1], physicsClientId=cid)
        p.createMultiBody(0, -1, ground, [half - 2.0, 0.0, -0.005], physicsClientId=cid)
        mark = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.006, 0.25, 0.001],
                                   rgbaColor=[0.3, 0.3, 0.3, 1], physicsClientId=cid)
        for x in np.arange(-2.0, ground_length_m - 2.0, MARK_SPACING_M):
            p.createMultiBody(0, -1, mark, [float(x), 0.0, 0.0005], physicsClientId=cid)

    def set_pose(self, position_m, orientation_xyzw, joint_positions_rad) -> None:
        """The pelvis frame's origin and orientation in the world, and the joints'
        positions (rad, in the order of the renderer's ``joints``)."""
        p, cid = self._p, self._client
        rot = np.array(p.getMatrixFromQuaternion(list(orientation_xyzw))).reshape(3, 3)
        com = np.asarray(position_m, float) + rot @ self._base_com  # pybullet's base frame
        p.resetBasePositionAndOrientation(self._body, com.tolist(), list(orientation_xyzw),
                                          physicsClientId=cid)
        for k, q in zip(self._joints, joint_positions_rad, strict=True):
            p.resetJointState(self._body, k, float(q), 0.0, physicsClientId=cid)

    def _in_world(self, side: str, points) -> list[np.ndarray]:
        p, cid = self._p, self._client
        s = p.getLinkState(self._body, self.feet[side], computeForwardKinematics=True,
                           physicsClientId=cid)
        rot = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        return [np.array(s[4]) + rot @ np.array(c) for c in points]

    def sole_corners_world(self) -> np.ndarray:
        """The eight sole corners (four per foot) in the world, (8, 3)."""
        return np.array([c for side in self.feet
                         for c in self._in_world(side, self._soles[side].corners())])

    def foot_box_corners_world(self, side: str) -> np.ndarray:
        """The eight corners of the ``side`` foot's box (its collision box, which its visual
        repeats) in the world, (8, 3)."""
        sole = self._soles[side]
        bottom = sole.corners()
        top = [(x, y, z + sole.size[2]) for x, y, z in bottom]
        return np.array(self._in_world(side, bottom + top))

    def render(self, target_x_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(RGB image (h, w, 3) uint8, the robot's pixels (h, w) bool, each pixel's robot
        link (pybullet's index, −1 the pelvis; −2 not the robot)) of the camera aimed at
        ``target_x_m``, by the TinyRenderer."""
        p, cam = self._p, self.camera
        _w, _h, rgba, _depth, seg = p.getCameraImage(
            cam.width_px, cam.height_px, cam.view(target_x_m), cam.projection(),
            renderer=p.ER_TINY_RENDERER, flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            physicsClientId=self._client)
        rgb = np.asarray(rgba, np.uint8).reshape(cam.height_px, cam.width_px, 4)[:, :, :3]
        seg = np.asarray(seg, np.int64).reshape(cam.height_px, cam.width_px)
        robot = (seg >= 0) & ((seg & ((1 << 24) - 1)) == self._body)
        links = np.where(robot, (seg >> 24) - 1, -2)
        return rgb, robot, links

    def close(self) -> None:
        if self._client >= 0:
            self._p.disconnect(physicsClientId=self._client)
            self._client = -1

    def __enter__(self) -> RobotRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def tile(frames: list[np.ndarray], columns: int) -> np.ndarray:
    """Frames of one size side by side, ``columns`` per row (left to right, then down), a
    white frame for the rest of the last row."""
    h, w, c = frames[0].shape
    rows = -(-len(frames) // columns)
    out = np.full((rows * h, columns * w, c), 255, np.uint8)
    for k, frame in enumerate(frames):
        r, col = divmod(k, columns)
        out[r * h:(r + 1) * h, col * w:(col + 1) * w] = frame
    return out


def frame_indices(t_s, period_s: float) -> list[int]:
    """Indices of the log's steps nearest to 0, period_s, 2 period_s, ... up to its end."""
    t = np.asarray(t_s)
    times = np.arange(t[0], t[-1] + 1e-9, period_s)
    return sorted({int(np.argmin(np.abs(t - x))) for x in times})


def walk_filmstrip(log, path: str | Path, period_s: float = 0.25, columns: int = 11,
                   camera: SideCamera | None = None) -> tuple[np.ndarray, list[float]]:
    """Render ``log`` (a GroundTruthLog with poses) every ``period_s`` and write the tiled
    PNG to ``path``; the image and the frames' sim times [s]."""
    import matplotlib.image

    picks = frame_indices(log.t_s, period_s)
    frames = []
    with RobotRenderer(camera, getattr(log, 'urdf', '') or None,
                       tuple(getattr(log, 'joint_names', ()) or ALL_JOINTS)) as renderer:
        for k in picks:
            renderer.set_pose(log.pelvis[k], log.orientation[k], log.q[k])
            frames.append(renderer.render(float(log.pelvis[k][0]))[0])
    image = tile(frames, min(columns, len(frames)))
    matplotlib.image.imsave(str(path), image)
    return image, [float(log.t_s[k]) for k in picks]
