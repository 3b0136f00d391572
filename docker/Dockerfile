# msbs on a regular ROS 2 Jazzy install (the official image), built with colcon, so that
#   docker run --rm -it msbs ros2 run msbs_plant_node plant_node
# works, as do `ros2 param set`, `ros2 launch msbs_bringup msbs_graph.launch.py` and `ros2 bag info`.
# Build from the repository root:  docker build -f docker/Dockerfile -t msbs .
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive

# ROS 2 packages the msbs packages depend on (package.xml), plus rosbag2 with MCAP storage so that
# `ros2 bag info` opens the recorded bags, and launch for the launch file.
RUN apt-get update && apt-get install -y --no-install-recommends \
        ros-jazzy-rclpy \
        ros-jazzy-ament-index-python \
        ros-jazzy-std-msgs \
        ros-jazzy-std-srvs \
        ros-jazzy-builtin-interfaces \
        ros-jazzy-rosgraph-msgs \
        ros-jazzy-rcl-interfaces \
        ros-jazzy-rosidl-default-generators \
        ros-jazzy-rosidl-default-runtime \
        ros-jazzy-ament-cmake \
        ros-jazzy-ament-flake8 \
        ros-jazzy-ament-pep257 \
        ros-jazzy-ros2launch \
        ros-jazzy-rosbag2 \
        ros-jazzy-rosbag2-storage-mcap \
        python3-colcon-common-extensions \
        python3-numba \
        python3-numpy \
        python3-scipy \
        python3-yaml \
        python3-matplotlib \
        python3-pytest \
        python3-pip \
    && rm -rf /var/lib/apt/lists/*

# Python packages that Ubuntu 24.04 does not ship (same names as requirements/requirements.in).
RUN python3 -m pip install --break-system-packages --no-cache-dir \
        rosbags \
        mcap \
        control \
        mcap-ros2-support \
        pytest-rerunfailures \
        "dask[distributed]"

WORKDIR /ws
COPY src/ /ws/src/
COPY requirements/ /ws/requirements/
# warm_up compiles the core's numba kernels into their on-disk cache (docs/performance.md, c)
RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --event-handlers console_cohesion- \
    && rm -rf build log \
    && source install/setup.bash \
    && python3 -m msbs_core.warm_up

COPY docker/entrypoint.sh /entrypoint.sh
RUN chmod +x /entrypoint.sh
# Discovery stays on this container's host unless the user overrides it (docker run -e ...); the
# ROS domain is the user's (docker run -e ROS_DOMAIN_ID=N; unset: domain 0, as in any ROS shell).
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
