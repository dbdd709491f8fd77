# One container per node: the sim, the master and the five right-leg slaves, on one
# user-defined bridge network (no host networking: DDS discovery by multicast inside the
# network, ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET). Every node reads its parameters from
# docker/params/right_leg.yaml (keyed by node name), as `ros2 run ... --params-file` would.
#
#   docker compose -f docker/compose.yaml up --build
#   docker compose -f docker/compose.yaml exec master .venv/bin/lower_body_ros2 topic hz /clock
#
# ROS_DOMAIN_ID (default 42) is the stack's DDS domain: run two stacks with two domains.
name: lower-body

x-node: &node
  image: lower-body:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  environment:
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-42}"
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
  networks: [ros]
  init: true
  stop_signal: SIGINT

services:
  sim:
    <<: *node
    command: [".venv/bin/sim", "--ros-args", "-r", "__node:=lower_body_sim",
              "--params-file", "docker/params/right_leg.yaml"]
  master:
    <<: *node
    command: [".venv/bin/master", "--ros-args", "-r", "__node:=master",
              "--params-file", "docker/params/right_leg.yaml"]
  right-hip-yaw-slave:
    <<: *node
    command: [".venv/bin/slave", "--ros-args", "-r", "__node:=right_hip_yaw_slave",
              "--params-file", "docker/params/right_leg.yaml"]
  right-hip-roll-slave:
    <<: *node
    command: [".venv/bin/slave", "--ros-args", "-r", "__node:=right_hip_roll_slave",
              "--params-file", "docker/params/right_leg.yaml"]
  right-hip-pitch-slave:
    <<: *node
    command: [".venv/bin/slave", "--ros-args", "-r", "__node:=right_hip_pitch_slave",
              "--params-file", "docker/params/right_leg.yaml"]
  right-knee-pitch-slave:
    <<: *node
    command: [".venv/bin/slave", "--ros-args", "-r", "__node:=right_knee_pitch_slave",
              "--params-file", "docker/params/right_leg.yaml"]
  right-ankle-pitch-slave:
    <<: *node
    command: [".venv/bin/slave", "--ros-args", "-r", "__node:=right_ankle_pitch_slave",
              "--params-file", "docker/params/right_leg.yaml"]

networks:
  ros:
    driver: bridge
