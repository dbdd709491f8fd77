"""The stack's default rates, shared by every node and tool that needs them."""

#: The sim's physics step [s]; each slave ticks once per step (/joint_states), so this is
#: also the servo period (1 kHz).
SIM_DT_S = 1e-3
#: The master's task rate [Hz]: one set-point per joint per task period (5 ms).
TASK_RATE_HZ = 200.0

# --- what a receiver accepts of the stamps it is sent (stamps are sim time, from 0) -------

#: The slowest task rate the master runs at [Hz]; a set-point is valid for one period.
MIN_TASK_RATE_HZ = 10.0
#: The longest validity a set-point may carry [s] (one period at the slowest task rate);
#: a longer one is rejected, so no set-point can turn off the stale-set-point hold.
MAX_SETPOINT_VALIDITY_S = 1.0 / MIN_TASK_RATE_HZ
#: How far ahead of a slave's newest reading a set-point may be stamped [s]: the master
#: plans at most four periods ahead (its ``setpoint_lookahead``) at the slowest rate, well
#: inside this. A set-point stamped further ahead is rejected, so none can evict the
#: set-points in use.
MAX_SETPOINT_LEAD_S = 1.0
#: The largest step forward in sim time from one reading to the next [s]. Lockstep steps
#: come one by one; in real time a longer silence has already tripped the sensor watchdog
#: (a slave that lost its sensor takes the next reading whatever its stamp). A reading
#: stamped further ahead is rejected, never latched.
MAX_STAMP_JUMP_S = 1.0
