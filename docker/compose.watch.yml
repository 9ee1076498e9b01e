# The router published on the Docker host's 127.0.0.1:7447 (loopback only), so that a ground station
# on the host can watch the run. It takes only the run's logins, which live in the project's key
# volume: copy the observer's out once the run has started (it may subscribe, never put):
#
#   docker-compose -f docker-compose.yml -f docker/compose.watch.yml up --exit-code-from recorder &
#   mkdir -m 700 bus && docker-compose exec -T recorder cat /keys/bus/observer.bus > bus/observer.bus
#   ROOST_BUS_CREDENTIALS=bus .venv/bin/roost monitor --zenoh tcp/127.0.0.1:7447 --run compose
version: "3.8"

services:
  zenoh:
    ports:
      - "127.0.0.1:7447:7447"
