# Where the eclipse/zenoh image cannot be pulled: the router from Roost's own image (roost-router),
# running the very configuration file docker-compose.yml hands zenohd (docker/zenoh-router.json5).
#
#   docker-compose -f docker-compose.yml -f docker/compose.local-router.yml up --exit-code-from recorder
version: "3.8"

services:
  zenoh:
    image: roost:latest
    command: ["roost-router", "--config", "/etc/zenoh/router.json5"]
    environment:
      ROOST_ZENOH: tcp/0.0.0.0:7447   # where it listens, as zenohd's -l
