"""Master: trajectory planning, gait, synchronisation and computed-torque model terms."""
