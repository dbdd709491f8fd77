"""The control maths of the paper, one module per block: drive train, second-order analysis,
gain design, PPD, servo, trajectories, CPG, gait, computed torque, the master's planner;
the walking controller's building blocks in :mod:`lower_body_control.walking`."""
