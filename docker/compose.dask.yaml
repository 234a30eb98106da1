# A Dask cluster on the project image for `python -m delay_tools sweep --scheduler ...`:
#   docker compose -f docker/compose.dask.yaml up --scale worker=4
#   python -m delay_tools sweep --grid delay=0.02:0.40:0.01 --grid wn=1:12:0.5 \
#       --scheduler tcp://localhost:8786 --out runs/map
# The workers import the same delay_tools as the client (same image): the sweep's batches are
# plain Python tasks (no ROS inside), results are identical to a local sweep.
x-dask: &dask
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: delay-loop
  networks: [dask]
  environment:
    OPENBLAS_NUM_THREADS: "1"
  # the workers import delay_tools from the colcon install, as the nodes do
  entrypoint: ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && source ros_ws/install/setup.bash && exec /home/delay/venv/bin/dask \"$@\"", "--"]

services:
  scheduler:
    <<: *dask
    command: ["scheduler", "--port", "8786", "--dashboard-address", ":8787"]
    ports: ["8786:8786", "8787:8787"]
  worker:
    <<: *dask
    command: ["worker", "tcp://scheduler:8786", "--nthreads", "1", "--nworkers", "1"]
    depends_on: [scheduler]

networks:
  dask: {}
