# The router published on the Docker host's 127.0.0.1:7447 (loopback only: the bus has no
# authentication yet), so that a ground station on the host can watch the run:
#
#   docker-compose -f docker-compose.yml -f docker/compose.watch.yml up --exit-code-from recorder
#   .venv/bin/roost monitor --zenoh tcp/127.0.0.1:7447 --run compose
version: "3.8"

services:
  zenoh:
    ports:
      - "127.0.0.1:7447:7447"
