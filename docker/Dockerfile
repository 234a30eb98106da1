# The delay-loop graph in a container, on the official ROS 2 Jazzy image.
# Build from the repository root:  docker build -f docker/Dockerfile -t delay-loop .
# Run the default experiment:      docker run --rm -v "$PWD/runs:/home/delay/delay_loop/runs" delay-loop
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# ROS parts from apt (they exist there); the apt versions follow the ros:jazzy tag, so they are
# not pinned one by one; the Python parts below use the project's pins.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
       python3-pip python3-venv python3-numpy python3-scipy python3-yaml \
       ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

RUN useradd --uid 1000 --create-home --shell /bin/bash delay
USER 1000
WORKDIR /home/delay/delay_loop
COPY --chown=1000:1000 . .

RUN python3 -m venv --system-site-packages /home/delay/venv \
    && /home/delay/venv/bin/pip install --no-cache-dir \
       cvxpy==1.9.3 clarabel==0.11.1 scs==3.3.2 mcap==1.6.0 mcap-ros2-support==0.6.0 \
       rosbags==0.11.9 matplotlib==3.11.2 pytest==9.2.0 pytest-timeout==2.4.0 \
       pyarrow==26.0.1 dask==2025.12.0 distributed==2025.12.0 tqdm==4.70.1

WORKDIR /home/delay/delay_loop/ros_ws
RUN source /opt/ros/jazzy/setup.bash && colcon build --symlink-install

WORKDIR /home/delay/delay_loop
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ENTRYPOINT ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && source ros_ws/install/setup.bash && exec /home/delay/venv/bin/python -m delay_tools run \"$@\"", "--"]
