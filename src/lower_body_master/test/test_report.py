"""The tracking report's encoder-resolution section: computed from the run, never asserted."""
from __future__ import annotations

import math

import numpy as np
from lower_body_description.actuators import load_actuators
from lower_body_master.bringup import report

JOINT = 'right_hip_yaw'


def _run(final_error_rad: float, moving_error_rad: float) -> report.Recording:
    """5 s of a joint tracking with a constant error, then ``final_error_rad`` at t = 5 s."""
    t = np.arange(0, 5001) * 1e-3
    e = np.full(t.size, moving_error_rad)
    e[-1] = final_error_rad
    z = np.zeros(t.size)
    series = report.JointSeries(t, z, e, z, z, z, z.astype(bool))
    return report.Recording({'joints': [JOINT], 'duration_s': 5.0, 'task': 'paper'},
                            {JOINT: series})


def test_one_encoder_count_is_two_pi_over_counts_times_gear_ratio():
    a = load_actuators()[JOINT]
    assert report.encoder_count_rad(JOINT) == 2 * math.pi / (a.encoder_counts_per_rev
                                                             * a.gear_ratio)
    assert 1e-6 < report.encoder_count_rad(JOINT) < 1e-4  # 4096 counts, η = 100: 1.5e-5 rad


def test_a_final_error_below_one_count_above_the_rms_is_named_as_resolution():
    count = report.encoder_count_rad(JOINT)
    text = report._resolution({'ctc': _run(0.7 * count, 0.1 * count),
                               'ppd': _run(30 * count, 20 * count)})
    assert f'{JOINT} {count:.2e}' in text
    assert 'ctc 1 of 1, ppd 0 of 1' in text
    assert f'(ctc {JOINT})' in text  # its final error exceeds its RMS: said why


def test_no_reason_is_given_where_no_final_error_exceeds_its_rms():
    count = report.encoder_count_rad(JOINT)
    text = report._resolution({'ctc': _run(0.2 * count, 0.5 * count)})
    assert 'ctc 1 of 1' in text and 'exceed the RMS' not in text
