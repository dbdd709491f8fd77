"""A sim on the ground (``base: planarized | floating``): the IMU, the foot wrenches and the
ground truth of each step, published after its ``/joint_states`` (docs/walking.md)."""
from __future__ import annotations

from geometry_msgs.msg import TransformStamped, WrenchStamped
from lower_body_msgs_py import topics
from lower_body_msgs_py.conversions import time_msg
from lower_body_runtime import qos
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

try:
    from tf2_msgs.msg import TFMessage
except ImportError:  # the PyPI wheels: the state publisher's fallback (topics.md)
    TFMessage = None


class GroundOutputs:
    """The ground sensors' publishers of ``node`` and their messages, reused every step."""

    def __init__(self, node):
        self._imu, self._odom = Imu(), Odometry()
        self._imu.header.frame_id = 'pelvis'
        self._odom.header.frame_id = 'world'
        self._odom.child_frame_id = 'pelvis'
        self._wrenches = {side: WrenchStamped() for side in topics.FOOT_WRENCH}
        for side, msg in self._wrenches.items():
            msg.header.frame_id = f'{side}_sole'
        self._tf = TransformStamped()
        self._tf.header.frame_id = 'world'
        self._tf.child_frame_id = 'pelvis'
        self.pub_imu = node.create_publisher(Imu, topics.IMU, qos.CONTROL)
        self.pub_wrench = {side: node.create_publisher(WrenchStamped, name, qos.CONTROL)
                           for side, name in topics.FOOT_WRENCH.items()}
        self.pub_odometry = node.create_publisher(Odometry, topics.GROUND_TRUTH_ODOMETRY,
                                                  qos.CONTROL)
        self._push = WrenchStamped()
        self._push.header.frame_id = 'world'
        self._push_last = (0.0, 0.0, 0.0)
        self.pub_push = node.create_publisher(WrenchStamped, topics.GROUND_TRUTH_PUSH,
                                              qos.CONTROL)
        if TFMessage is not None:
            self._tf_wrap = lambda t: TFMessage(transforms=[t])
            self.pub_base_tf = node.create_publisher(TFMessage, topics.TF, qos.TF)
        else:
            self._tf_wrap = lambda t: t
            self.pub_base_tf = node.create_publisher(TransformStamped, topics.TF_FALLBACK,
                                                     qos.TF)

    def publish(self, stamp_ns: int, ph) -> None:
        """The IMU, the foot wrenches and the base's ground truth of ``ph`` (a
        ``GroundLowerBody``) at ``stamp_ns``."""
        stamp = time_msg(stamp_ns)
        imu = ph.imu()
        m = self._imu
        m.header.stamp = stamp
        _quaternion(m.orientation, imu.orientation)
        _vector(m.angular_velocity, imu.angular_velocity)
        _vector(m.linear_acceleration, imu.specific_force)
        self.pub_imu.publish(m)
        for side, msg in self._wrenches.items():
            w = ph.foot_wrench(side)
            msg.header.stamp = stamp
            _vector(msg.wrench.force, w.force)
            _vector(msg.wrench.torque, w.torque)
            self.pub_wrench[side].publish(msg)
        s = ph.base_state()
        o = self._odom
        o.header.stamp = stamp
        _vector(o.pose.pose.position, s.position)
        _quaternion(o.pose.pose.orientation, s.orientation)
        rot_t = s.rotation.T  # nav_msgs: the twist in the child frame
        _vector(o.twist.twist.linear, rot_t @ s.linear_velocity)
        _vector(o.twist.twist.angular, rot_t @ s.angular_velocity)
        self.pub_odometry.publish(o)
        t = self._tf
        t.header.stamp = stamp
        _vector(t.transform.translation, s.position)
        _quaternion(t.transform.rotation, s.orientation)
        self.pub_base_tf.publish(self._tf_wrap(t))
        push = tuple(float(f) for f in ph.push_force_n)
        if push != self._push_last:  # a push began or ended in the step just taken
            self._push_last = push
            self._push.header.stamp = stamp
            _vector(self._push.wrench.force, push)
            self.pub_push.publish(self._push)


def _vector(msg, values) -> None:
    """Fill a geometry_msgs Vector3 or Point from three numbers."""
    msg.x, msg.y, msg.z = (float(x) for x in values)


def _quaternion(msg, xyzw) -> None:
    msg.x, msg.y, msg.z, msg.w = (float(x) for x in xyzw)
