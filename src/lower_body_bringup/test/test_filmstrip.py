"""The filmstrip's renderer (``lower_body_bringup.filmstrip``): the robot's pixels where the
camera's projection of its kinematics puts them, and the tiled strip's size."""
from __future__ import annotations

import math
from types import SimpleNamespace

import matplotlib.image
import numpy as np
import pytest
from lower_body_bringup.filmstrip import RobotRenderer, SideCamera, frame_indices, walk_filmstrip
from lower_body_description.base import sole
from lower_body_description.paths import urdf_path
from lower_body_description.robot_model import import_pinocchio
from lower_body_msgs_py.joints import ALL_JOINTS

BENT = {'right_hip_pitch': -0.3, 'right_knee_pitch': 0.6, 'right_ankle_pitch': -0.3,
        'left_hip_pitch': -0.45, 'left_knee_pitch': 0.9, 'left_ankle_pitch': -0.45}
Q = [BENT.get(j, 0.0) for j in ALL_JOINTS]


@pytest.fixture(scope='module')
def renderer():
    with RobotRenderer(SideCamera(width_px=240, height_px=300)) as r:
        yield r


@pytest.mark.parametrize('pose', [
    ((0.3, 0.0, 0.78), (0.0, 0.0, 0.0, 1.0)),  # level, soles in the air
    ((1.1, 0.0, 0.80), (0.0, math.sin(0.1), 0.0, math.cos(0.1))),  # pitched 11.5°, ahead
])
def test_the_robots_pixels_are_where_the_projection_of_its_soles_says(renderer, pose):
    """The lowest row of the robot's pixels (the segmentation mask) is the projected sole
    corners' lowest, and the near (right) foot's pixels span the projection of its box's
    corners in rows and columns, within 2 pixels."""
    position, orientation = pose
    renderer.set_pose(position, orientation, Q)
    corners = renderer.sole_corners_world()
    assert corners[:, 2].min() > 0.01  # above the ground: nothing hides the soles
    _rgb, robot, links = renderer.render(position[0])
    rows = np.flatnonzero(robot.any(axis=1))
    projected = renderer.camera.project(corners, position[0])
    # a pixel k covers [k, k + 1): the last covered row is below the projected edge
    assert rows.max() + 1 == pytest.approx(projected[:, 1].max(), abs=2.0)
    foot = links == renderer.feet['right']
    box = renderer.camera.project(renderer.foot_box_corners_world('right'), position[0])
    foot_rows, foot_cols = np.flatnonzero(foot.any(axis=1)), np.flatnonzero(foot.any(axis=0))
    assert foot_rows.max() + 1 == pytest.approx(box[:, 1].max(), abs=2.0)
    assert foot_cols.min() == pytest.approx(box[:, 0].min(), abs=2.0)
    assert foot_cols.max() + 1 == pytest.approx(box[:, 0].max(), abs=2.0)
    # the robot is where the camera aims: around the image's middle column
    cols = np.flatnonzero(robot.any(axis=0))
    assert abs(0.5 * (cols.min() + cols.max()) - 120) < 40


def test_the_pose_is_the_pelvis_frames_and_the_joints(renderer):
    """The renderer's sole corners are Pinocchio's forward kinematics of the pose (the
    pelvis frame's origin and orientation, the joints), to 1e-6 m (pybullet's link states are
    single precision)."""
    pin = import_pinocchio()
    model = pin.buildModelFromUrdf(str(urdf_path()))
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.array(Q))
    position, half = np.array([0.7, 0.0, 0.8]), 0.12
    renderer.set_pose(position, (0.0, math.sin(half), 0.0, math.cos(half)), Q)
    rot = np.array([[math.cos(2 * half), 0, math.sin(2 * half)], [0, 1, 0],
                    [-math.sin(2 * half), 0, math.cos(2 * half)]])
    expected = [position + rot @ data.oMf[model.getFrameId(s.link)].act(np.array(c))
                for s in (sole('right'), sole('left')) for c in s.corners()]
    assert np.abs(renderer.sole_corners_world() - np.array(expected)).max() < 1e-6


def test_the_camera_moves_the_robot_in_the_image_as_projected(renderer):
    """Aimed 0.2 m behind the robot, its pixels move right by the projection's offset."""
    renderer.set_pose((0.5, 0.0, 0.78), (0.0, 0.0, 0.0, 1.0), Q)
    corners = renderer.sole_corners_world()
    _rgb, at, _ = renderer.render(0.5)
    _rgb, behind, _ = renderer.render(0.3)
    shift = (renderer.camera.project(corners, 0.3)[:, 0].min()
             - renderer.camera.project(corners, 0.5)[:, 0].min())
    assert shift > 10  # a visible move, +x to the right
    moved = np.flatnonzero(behind.any(axis=0)).min() - np.flatnonzero(at.any(axis=0)).min()
    assert moved == pytest.approx(shift, abs=2.0)


def test_a_filmstrip_of_n_frames_has_their_tiles(tmp_path):
    """13 poses 0.25 s apart from a 3-s log: 13 frames in rows of 5, the PNG that size."""
    t = np.arange(1, 3001) * 1e-3
    x = 0.25 * t
    log = SimpleNamespace(t_s=list(t), pelvis=[np.array([xi, 0.0, 0.78]) for xi in x],
                          orientation=[np.array([0.0, 0.0, 0.0, 1.0])] * len(t),
                          q=[np.array(Q)] * len(t))
    picks = frame_indices(log.t_s, 0.25)
    assert len(picks) == 12  # 0.001 s to 2.751 s; 3.0 is beyond the log's 3.0 - 0.001
    cam = SideCamera(width_px=64, height_px=80)
    image, times = walk_filmstrip(log, tmp_path / 'strip.png', 0.25, columns=5, camera=cam)
    assert image.shape == (3 * 80, 5 * 64, 3)
    assert times == pytest.approx([0.001 + 0.25 * k for k in range(12)], abs=1e-9)
    png = matplotlib.image.imread(str(tmp_path / 'strip.png'))
    assert png.shape[:2] == (3 * 80, 5 * 64)
    assert (image[:, 4 * 64:][80 * 2:] == 255).all()  # the last row's unused tiles: white
    assert (image[:80, :64] != 255).any()  # a drawn frame
