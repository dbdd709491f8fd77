"""The master's loops on the ground sensors during a ground walk (no rclpy).

Each task tick, with the IMU and foot-wrench readings of one period before it
(:class:`~lower_body_master.ground_sensors.GroundSensors`):

* the floating-base feed-forward (``ctc``) gets the measured pitch and wrenches, if the
  task's dynamics model uses them;
* the CoM-ZMP feedback (``lower_body_control.walking.stabilizer.ComOffset``) moves the
  pattern's CoM by the measured ZMP and the CoM that the stance leg's encoders and the IMU
  give, against the pattern's (never the sim's ground truth);
* the gait's phase reset (``lower_body_control.walking.phase_reset``) shifts the rest of the
  walk at each touchdown the wrenches report.
"""
from __future__ import annotations

from typing import Callable

from lower_body_control.ground_walk import GroundWalkTask
from lower_body_control.walking.phase_reset import PhaseReset
from lower_body_master.ground_sensors import GroundSensors, pitch_from_quaternion
from lower_body_msgs_py.conversions import stamp_ns
from lower_body_msgs_py.errors import InvalidInputError

#: The stance foot's least vertical force [N] for the CoM-ZMP feedback to act (below it the
#: robot is in the air: nothing to correct against).
MIN_STANCE_FORCE_N = 50.0


class GroundLoop:
    """The ground sensors' readings and what the master closes on them (module docstring).

    ``reject(reason)`` is told of a reading the feed-forward refuses, ``warn(text)`` of a
    phase reset the task refuses.
    """

    def __init__(self, settings, reject: Callable[[str], None], warn: Callable[[str], None]):
        self.settings = settings
        self.sensors = GroundSensors(settings.task_period_ns)
        self.phase_reset = None
        self.com_feedback = None
        self._stance_ik = None
        self._reject, self._warn = reject, warn

    # --- the readings, off the wire ----------------------------------------------------------

    def on_imu(self, msg) -> None:
        """A ``sensor_msgs/Imu``."""
        o, w = msg.orientation, msg.angular_velocity
        self.sensors.add_imu(stamp_ns(msg.header.stamp),
                             pitch_from_quaternion(o.x, o.y, o.z, o.w), w.y,
                             (o.x, o.y, o.z, o.w), (w.x, w.y, w.z))

    def on_wrench(self, side: str, msg) -> None:
        """A ``geometry_msgs/WrenchStamped`` of the ``side`` foot."""
        f, m = msg.wrench.force, msg.wrench.torque
        self.sensors.add_wrench(side, stamp_ns(msg.header.stamp),
                                [f.x, f.y, f.z, m.x, m.y, m.z])

    # --- the loops ---------------------------------------------------------------------------

    def start(self, task) -> None:
        """A task starts: the phase reset and the CoM feedback of a ground walk."""
        if not isinstance(task, GroundWalkTask):
            return
        if self.settings.phase_reset:
            self.phase_reset = PhaseReset.of_plan(task.pattern.plan)
        if self.settings.zmp_feedback:
            from lower_body_control.walking.leg_ik import LegIk
            from lower_body_control.walking.stabilizer import ComOffset, ZmpFeedback
            self.com_feedback = ComOffset(ZmpFeedback(*self.settings.zmp_feedback),
                                          self.settings.task_period_ns * 1e-9)
            self._stance_ik = LegIk(robot=self.settings.robot)

    def tick(self, t: int, planner, q, next_change_ns: int) -> None:
        """The tick at ``t`` [ns]: the planner's dynamics and task get this tick's readings;
        ``q`` the measured joint positions, ``next_change_ns`` the first set-point not sent
        yet (where a phase reset may start to shift the walk)."""
        reading = self.sensors.for_tick(t)
        if reading is None:
            return
        measure = getattr(planner.dynamics, 'measure_reading', None)
        if measure is not None:
            try:
                measure(reading)
            except InvalidInputError as err:
                self._reject(f'ground sensors: {err}')
        task = planner.task
        if not isinstance(task, GroundWalkTask):
            return
        at = planner.task_time_s(reading.stamp_ns)
        if self.com_feedback is not None:
            self._stabilise(task, at, reading, q)
        if self.phase_reset is None:
            return
        delay = self.phase_reset.update(at, task.pattern_time(at), task.delay(at)[0],
                                        {side: w[2] for side, w in reading.wrenches.items()})
        if delay is not None:
            try:
                task.shift(planner.task_time_s(next_change_ns), delay,
                           self.phase_reset.params.blend_s)
            except InvalidInputError as err:
                self._warn(f'master: phase reset refused: {err}')

    def _stabilise(self, task: GroundWalkTask, at: float, reading, q) -> None:
        """The CoM-ZMP feedback: the measured ZMP and the CoM the stance leg's kinematics and
        the IMU give, against the pattern's."""
        from lower_body_control.walking.leg_ik import sole_pose
        from lower_body_control.walking.stabilizer import measured_zmp, stance_com
        from lower_body_description.robot_model import import_pinocchio

        pin = import_pinocchio()
        tau = task.pattern_time(at)
        plan = task.pattern.plan
        soles = {side: sole_pose((f := plan.footstep(side, tau)).x_m, f.y_m, 0.0, f.yaw_rad)
                 for side in reading.wrenches}
        wrenches = {side: (w[:3], w[3:]) for side, w in reading.wrenches.items()}
        stance = max(reading.wrenches, key=lambda side: reading.wrenches[side][2])
        if reading.wrenches[stance][2] < MIN_STANCE_FORCE_N:
            return
        zmp = measured_zmp(soles, wrenches)
        pattern = task.pattern_sample(at)
        if self.settings.base == 'planarized':
            rotation = pin.utils.rotate('y', reading.pitch_rad)
        else:  # free: the IMU's whole orientation
            x, y, z, w = reading.orientation
            rotation = pin.Quaternion(w, x, y, z).toRotationMatrix()
        com = stance_com(self._stance_ik, q, rotation, stance, soles[stance])
        axes = (0,) if self.settings.base == 'planarized' else (0, 1)
        task.com_offset = self.com_feedback.update(zmp, pattern.zmp, com, pattern.com,
                                                   axes).copy()
