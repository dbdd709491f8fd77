# One image for every node of the stack (docker/compose.yaml runs one container per node).
# The install steps are the Makefile's: `make install` is what CI and a developer run, so the
# image gets the same pinned requirements (requirements.txt + constraints.txt) and the five
# packages installed editable in /lower_body/.venv, console scripts in .venv/bin.
#
#   docker build -f docker/Dockerfile -t lower-body .        (from the repository root)
FROM python:3.11-slim

# make runs the install; g++ only in case a pinned wheel is missing for this platform
RUN apt-get update \
    && apt-get install -y --no-install-recommends make g++ \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /lower_body
COPY Makefile requirements.txt constraints.txt ./
COPY src/ src/
RUN make install PYTHON=python3
COPY docker/ docker/

# Containers on one user-defined bridge network discover each other by multicast (SUBNET);
# set the same ROS_DOMAIN_ID in every container of a stack.
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET \
    PYTHONUNBUFFERED=1 \
    RCUTILS_COLORIZED_OUTPUT=0
CMD [".venv/bin/lower_body_ros2", "--help"]
