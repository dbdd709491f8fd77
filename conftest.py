"""Test-session isolation: a ROS domain of its own and localhost-only discovery.

Every test session that may start DDS participants gets a distinct ROS_DOMAIN_ID (from
the process id), so parallel runs on one machine never see each other.
"""
import os

os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('MPLBACKEND', 'Agg')
