# Roost in containers (docs/protocol.md, "Processes"): the upstream Zenoh router and our four services, one image.
#
#   docker-compose up --build --exit-code-from drone          # scenario 1 in real time
#   ROOST_SCENARIO=scenarios/scenario2.yaml ROOST_SPEEDUP=max docker-compose up --exit-code-from drone
#
# Every endpoint is a ROOST_* variable (README, "Running a scenario"). Inside the compose network the
# service names are the hosts; ground-station traffic goes to the Docker host's UDP 14550, where
# MAVProxy or QGroundControl listen. tests/test_sitl_compose.py runs these very commands as local
# processes, so this file cannot rot.
version: "3.8"

x-roost: &roost
  build: .
  image: roost:latest
  working_dir: /roost
  volumes:
    - ./scenarios:/roost/scenarios:ro
  environment:
    ROOST_SCENARIO: ${ROOST_SCENARIO:-scenarios/scenario1.yaml}
    ROOST_SEED: ${ROOST_SEED:-}
    ROOST_RUN: ${ROOST_RUN:-compose}
    ROOST_SPEEDUP: ${ROOST_SPEEDUP:-1}
    ROOST_ZENOH: tcp/zenoh:7447
    ROOST_GUIDANCE_UDP: guidance:14560
    ROOST_DRONE_UDP: drone:14540
    ROOST_GCS_UDP: ${ROOST_GCS_UDP:-host.docker.internal:14550}
  extra_hosts:
    - "host.docker.internal:host-gateway"
  depends_on:
    - zenoh

services:
  zenoh:
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}   # the version of the eclipse-zenoh Python package
    ports:
      - "7447:7447"

  guidance:
    <<: *roost
    command: ["roost-guidance"]

  aircraft:
    <<: *roost
    command: ["roost-aircraft"]

  drone:
    <<: *roost
    command: ["roost-drone"]
    depends_on:
      - zenoh
      - guidance
      - aircraft

  gcs:
    <<: *roost
    command: ["roost", "monitor", "--plain", "--zenoh", "tcp/zenoh:7447", "--run", "${ROOST_RUN:-compose}"]
