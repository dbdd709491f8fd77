"""The joint sensor model: encoder quantisation and seeded noise (lower_body_sim.sensor)."""
import math

import numpy as np
from lower_body_sim.sensor import Sensor, SensorModel


def test_a_reading_is_the_nearest_encoder_step_of_the_true_angle():
    """2π/(N·η) per count: a 4096-count encoder behind a 100:1 gear reads 15.3 µrad steps."""
    model = SensorModel.from_encoders(np.array([4096, 1000, 4096]), np.array([100, 50, 1]))
    steps = 2 * math.pi / np.array([4096 * 100, 1000 * 50, 4096])
    q = np.random.default_rng(1).uniform(-3, 3, (200, 3))
    for row in q:
        q_m, v_m = Sensor(model).read(row, np.array([0.5, -0.5, 0.0]))
        counts = q_m / steps
        assert np.allclose(counts, np.round(counts), atol=1e-6)      # whole counts
        assert np.all(np.abs(q_m - row) <= steps / 2 + 1e-15)        # the nearest one
        assert v_m.tolist() == [0.5, -0.5, 0.0]                      # velocity as is


def test_unquantised_joints_read_the_true_angle_and_the_input_is_not_touched():
    model = SensorModel(np.array([0.0, 0.01]))
    q = np.array([0.123456789, 0.123456789])
    q_m, _ = Sensor(model).read(q, np.zeros(2))
    assert q_m[0] == q[0] and q_m[1] == 0.12
    assert q.tolist() == [0.123456789, 0.123456789]


def test_noise_is_seeded():
    model = SensorModel(np.zeros(3), position_noise_rad=1e-3, velocity_noise_rad_s=1e-2, seed=7)
    a = [Sensor(model).read(np.zeros(3), np.zeros(3)) for _ in range(2)]
    assert np.array_equal(a[0][0], a[1][0]) and np.array_equal(a[0][1], a[1][1])
    assert 0 < np.std(a[0][0]) and np.all(np.abs(a[0][0]) < 5e-3)
