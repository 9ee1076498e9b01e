# Where the eclipse/zenoh image cannot be pulled: the router from Roost's own image (roost-router),
# running the very configuration file docker-compose.yml hands zenohd (/keys/bus/zenohd.json5, the
# run's logins and access control, which the recorder writes), listening on ROOST_ZENOH as zenohd's
# -l, and starting once that file exists (ROOST_START_AFTER, from docker-compose.yml). zenohd
# itself counts no refusals (summary.json's bus.refused is then null).
#
#   docker-compose -f docker-compose.yml -f docker/compose.local-router.yml up --exit-code-from recorder
version: "3.8"

services:
  zenoh:
    image: roost:latest
    entrypoint: ["roost-router"]
    # and counts what it refuses (denied puts by login and key, refused logins) into the run
    # directory, where the recorder reads it for summary.json (harness/bus_refusals.py)
    command: ["--config", "/keys/bus/zenohd.json5",
              "--refusals", "/roost/runs/${ROOST_RUN:-compose}/bus_refusals.json"]
    volumes:
      - ${ROOST_RUNS:-./runs}:/roost/runs
