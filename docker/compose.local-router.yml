# Where the eclipse/zenoh image cannot be pulled: the router from Roost's own image (roost-router),
# running the very configuration file docker-compose.yml hands zenohd (/keys/bus/zenohd.json5, the
# run's logins and access control, which the recorder writes), listening on ROOST_ZENOH as zenohd's
# -l, and starting once that file exists (ROOST_START_AFTER, from docker-compose.yml).
#
#   docker-compose -f docker-compose.yml -f docker/compose.local-router.yml up --exit-code-from recorder
version: "3.8"

services:
  zenoh:
    image: roost:latest
    entrypoint: ["roost-router"]
    command: ["--config", "/keys/bus/zenohd.json5"]
