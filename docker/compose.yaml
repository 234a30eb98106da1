# One service per node on a private network, bags on a volume.
#   docker compose -f docker/compose.yaml up --abort-on-container-exit
# Every service uses the image of docker/Dockerfile; ROS discovery stays inside the network.
x-node: &node
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: delay-loop
  networks: [loop]
  environment:
    ROS_DOMAIN_ID: "42"
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET   # the private compose network only
  entrypoint: ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && source ros_ws/install/setup.bash && exec /home/delay/venv/bin/python -m \"$@\"", "--"]

services:
  recorder:
    <<: *node
    command: ["delay_tools.recorder_node", "--ros-args", "-p", "output:=/bags/compose_run"]
    volumes: ["bags:/bags"]
  relay:
    <<: *node
    command: ["delay_tools.relay_node", "--ros-args", "-p", "delay:=0.1"]
  controller:
    <<: *node
    command: ["delay_controller.controller_node"]
  plant:
    <<: *node
    command: ["delay_plant.plant_node", "--ros-args", "-p", "duration:=10.0",
              "-p", "min_state_subscribers:=2", "-p", "min_clock_subscribers:=2"]

networks:
  loop:
    internal: true

volumes:
  bags: {}
