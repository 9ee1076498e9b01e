# Roost in containers (docs/protocol.md, "Processes"): the upstream Zenoh router and our services, one image.
#
#   docker-compose up --build --exit-code-from recorder          # scenario 1 in real time
#   ROOST_SCENARIO=scenarios/scenario2.yaml ROOST_SPEEDUP=max docker-compose up --exit-code-from recorder
#
# As safe as `roost up`: the one-shot `init` service writes a fresh signing key for the command link
# (guidance ↔ drone) into the named volume `roost-keys` and readies the run directory; the drone and
# the guidance service read the key from there (ROOST_SIGNING_KEY_FILE), so the link is signed and
# the drone refuses unsigned setpoints. It writes the fleet key too (ROOST_FLEET_KEY_FILE): the
# aircraft signs its broadcasts and the guidance service keeps only signed history. The run directory ./runs/<run>/ (ROOST_RUNS to move it) gets
# scenario.yaml, one .tlog per process, the guidance journal, telemetry.jsonl/.mcap and summary.json
# (written by the `recorder` service at the verdict). The guidance service is restarted on failure and
# resumes from its journal, as under `roost up`.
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
    - roost-keys:/keys:ro
    - ${ROOST_RUNS:-./runs}:/roost/runs
  environment: &env
    ROOST_SCENARIO: ${ROOST_SCENARIO:-scenarios/scenario1.yaml}
    ROOST_SEED: ${ROOST_SEED:-}
    ROOST_RUN: ${ROOST_RUN:-compose}
    ROOST_SPEEDUP: ${ROOST_SPEEDUP:-1}
    ROOST_ZENOH: tcp/zenoh:7447
    ROOST_GUIDANCE_UDP: guidance:14560
    ROOST_DRONE_UDP: drone:14540
    ROOST_GCS_UDP: ${ROOST_GCS_UDP:-host.docker.internal:14550}
    ROOST_SIGNING_KEY_FILE: /keys/signing.key
    ROOST_FLEET_KEY_FILE: /keys/fleet.key
  extra_hosts:
    - "host.docker.internal:host-gateway"
  depends_on:
    zenoh:
      condition: service_started
    init:
      condition: service_completed_successfully

services:
  zenoh:
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}   # the version of the eclipse-zenoh Python package
    ports:
      - "7447:7447"

  init:
    build: .
    image: roost:latest
    working_dir: /roost
    volumes:
      - ./scenarios:/roost/scenarios:ro
      - roost-keys:/keys
      - ${ROOST_RUNS:-./runs}:/roost/runs
    environment: *env
    command: ["roost", "init-run", "--key-dir", "/keys", "--run-dir", "/roost/runs/${ROOST_RUN:-compose}"]
    restart: "no"

  recorder:
    <<: *roost
    command: ["roost", "record", "--run-dir", "/roost/runs/${ROOST_RUN:-compose}"]
    healthcheck:
      test: ["CMD", "roost", "health", "--file", "/roost/runs/${ROOST_RUN:-compose}/telemetry.jsonl"]
      interval: 2s
      timeout: 5s
      retries: 15

  guidance:
    <<: *roost
    command: ["roost-guidance", "--tlog", "/roost/runs/${ROOST_RUN:-compose}/guidance.tlog",
              "--journal", "/roost/runs/${ROOST_RUN:-compose}/guidance.journal.jsonl"]
    restart: on-failure:5
    healthcheck:
      test: ["CMD", "roost", "health", "--udp", "14560"]
      interval: 2s
      timeout: 5s
      retries: 15

  aircraft:
    <<: *roost
    command: ["roost-aircraft", "--tlog", "/roost/runs/${ROOST_RUN:-compose}/aircraft.tlog"]

  drone:
    <<: *roost
    command: ["roost-drone", "--tlog", "/roost/runs/${ROOST_RUN:-compose}/drone.tlog"]
    healthcheck:
      test: ["CMD", "roost", "health", "--udp", "14540"]
      interval: 2s
      timeout: 5s
      retries: 15
    depends_on:
      zenoh:
        condition: service_started
      init:
        condition: service_completed_successfully
      recorder:
        condition: service_healthy
      guidance:
        condition: service_healthy
      aircraft:
        condition: service_started

  gcs:
    <<: *roost
    command: ["roost", "monitor", "--plain", "--zenoh", "tcp/zenoh:7447", "--run", "${ROOST_RUN:-compose}"]

  # A Dask cluster from the same image, for `roost campaign --scheduler` (README, "Campaigns on a
  # cluster"); started only with the profile, e.g. four worker containers, one process per core each:
  #
  #   docker-compose --profile cluster up --scale worker=4 scheduler worker
  #   .venv/bin/roost campaign scenarios/scenario1.yaml --runs 1000 --scheduler tcp://localhost:8786
  scheduler:
    image: roost:latest
    build: .
    profiles: ["cluster"]
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    ports:
      - "8786:8786"

  worker:
    image: roost:latest
    build: .
    profiles: ["cluster"]
    # One single-threaded process per core: a run is pure Python, so threads would share one core.
    # --preload: each worker imports Roost as it starts, not inside its first run.
    command: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "${ROOST_WORKER_PROCS:-auto}",
              "--nthreads", "1", "--no-dashboard", "--preload", "harness.campaign"]
    depends_on:
      - scheduler

volumes:
  roost-keys:
