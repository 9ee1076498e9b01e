# Roost in containers (docs/compose.md): the upstream Zenoh router and our services from one image.
#
#   docker-compose up --build --exit-code-from recorder        # scenario 1 in real time
#   ROOST_SCENARIO=scenarios/scenario2.yaml ROOST_SPEEDUP=max docker-compose up --exit-code-from recorder
#   docker-compose down
#
# The exit status is the recorder's, as `roost up`'s: 0 landed, 1 missed or timeout, 2 bad input.
# `--exit-code-from` stops every service as soon as one exits, so no service here is one-shot: the
# recorder starts first (`roost record --key-dir`), checks the scenario, writes this run's keys and
# the bus's logins and readies the run directory, and once it records writes /keys/ready; the guidance service, the
# aircraft and the drone wait for that file (ROOST_START_AFTER), and after their run they stay
# (ROOST_HOLD_UNTIL) until the recorder has written summary.json and exited. compose's depends_on
# conditions are not used for this: where a service they wait for has exited (bad input), `up`
# stops with compose's own error instead of the recorder's status.
#
# As safe as `roost up`: the keys live in the volume `run-keys`, a tmpfs that exists while the run's
# containers do (never on disk, empty at each run). The command link (guidance ↔ drone) is signed
# with the fresh key (ROOST_SIGNING_KEY_FILE), so the drone refuses unsigned setpoints; the aircraft
# signs its broadcasts with the fleet key (ROOST_FLEET_KEY_FILE) and the guidance service keeps only
# signed history. The run bus is closed as under `roost up` (docs/security.md, "The run bus"): the
# recorder writes the run's logins and zenohd's configuration into /keys/bus/ first, the router starts
# once that configuration exists and takes only those logins (user and password), each putting only
# its own keys; every service logs in with its own (ROOST_BUS_CREDENTIALS), the recorder and the
# monitor as observers, which may put nothing. ./runs/<ROOST_RUN>/ (ROOST_RUNS to move it) gets scenario.yaml, one .tlog per
# process, the guidance journal, telemetry.jsonl/.mcap and summary.json. The guidance service is
# restarted on failure and resumes from its journal, as under `roost up`.
#
# Every endpoint is a ROOST_* variable (docs/protocol.md, "Endpoints"). Inside the compose network the
# service names are the hosts; ground-station traffic goes to the Docker host's UDP 14550, where
# MAVProxy or QGroundControl listen. Where Docker Hub cannot be reached, docker/base-from-debian
# makes the base image and docker/compose.local-router.yml runs the router from our own image.
# tests/system/test_compose_real.py runs this file in Docker, tests/system/test_sitl_compose.py its commands as
# local processes.
version: "3.8"

x-roost: &roost
  build: &build
    context: .
    args:
      BASE: ${ROOST_BASE:-python:3.11-slim}
  image: roost:latest
  working_dir: /roost
  volumes:
    - ./scenarios:/roost/scenarios:ro
    - run-keys:/keys:ro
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
    ROOST_BUS_CREDENTIALS: /keys/bus
    ROOST_START_AFTER: /keys/ready
    ROOST_HOLD_UNTIL: /roost/runs/${ROOST_RUN:-compose}/summary.json
  extra_hosts:
    - "host.docker.internal:host-gateway"
  depends_on: [recorder]   # the order compose starts them in; the files above do the waiting

services:
  zenoh:
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}   # the version of the eclipse-zenoh Python package
    # zenohd runs this run's router configuration, which the recorder writes into the key volume
    # before anything else (roost.bus.write_credentials: user/password logins, access control; the
    # file appears whole): so it starts once that file exists. -l: where it listens (ROOST_ZENOH).
    entrypoint: ["/bin/sh", "-c", "while [ ! -e \"$$ROOST_START_AFTER\" ]; do sleep 0.2; done; exec /entrypoint.sh -c /keys/bus/zenohd.json5 -l \"$$ROOST_ZENOH\""]
    environment:
      ROOST_ZENOH: tcp/0.0.0.0:7447
      ROOST_START_AFTER: /keys/bus/zenohd.json5
    volumes:
      - run-keys:/keys:ro
    depends_on: [recorder]
    # No published port: the run's services log in with the key volume's credentials, which no
    # client outside this project sees. docker/compose.watch.yml publishes it on the Docker host's
    # loopback, for `roost monitor` there with the observer's login.

  recorder:
    <<: *roost
    command: ["roost", "record", "--key-dir", "/keys", "--ready", "/keys/ready",
              "--run-dir", "/roost/runs/${ROOST_RUN:-compose}"]
    volumes:
      - ./scenarios:/roost/scenarios:ro
      - run-keys:/keys
      - ${ROOST_RUNS:-./runs}:/roost/runs
    healthcheck:
      test: ["CMD", "roost", "health", "--file", "/keys/ready"]
      interval: 1s
      timeout: 5s
      retries: 60
    depends_on: []   # the first to start: everything waits for its files

  guidance:
    <<: *roost
    command: ["roost-guidance", "--tlog", "/roost/runs/${ROOST_RUN:-compose}/guidance.tlog",
              "--journal", "/roost/runs/${ROOST_RUN:-compose}/guidance.journal.jsonl"]
    restart: on-failure:5
    healthcheck:
      test: ["CMD", "roost", "health", "--udp", "14560"]
      interval: 1s
      timeout: 5s
      retries: 60

  aircraft:
    <<: *roost
    command: ["roost-aircraft", "--tlog", "/roost/runs/${ROOST_RUN:-compose}/aircraft.tlog"]

  drone:
    <<: *roost
    command: ["roost-drone", "--tlog", "/roost/runs/${ROOST_RUN:-compose}/drone.tlog"]
    healthcheck:
      test: ["CMD", "roost", "health", "--udp", "14540"]
      interval: 1s
      timeout: 5s
      retries: 60

  gcs:
    <<: *roost
    command: ["roost", "monitor", "--plain", "--run", "${ROOST_RUN:-compose}"]
    depends_on: [zenoh]

  # A Dask cluster from the same image, for `roost campaign --scheduler` (docs/cluster.md); started only with the profile, e.g. four worker containers, one process per core each:
  #
  #   docker-compose --profile cluster up --scale worker=4 scheduler worker
  #   .venv/bin/roost campaign scenarios/scenario1.yaml --runs 1000 --scheduler tcp://localhost:8786
  scheduler:
    image: roost:latest
    build: *build
    profiles: ["cluster"]
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    ports:
      - "8786:8786"

  worker:
    image: roost:latest
    build: *build
    profiles: ["cluster"]
    # One single-threaded process per core: a run is pure Python, so threads would share one core.
    # --preload: each worker imports Roost as it starts, not inside its first run.
    command: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "${ROOST_WORKER_PROCS:-auto}",
              "--nthreads", "1", "--no-dashboard", "--preload", "harness.campaign"]
    depends_on:
      - scheduler

volumes:
  run-keys:   # tmpfs: mounted while a container uses it, gone (with the keys) when the last one stops
    driver_opts: {type: tmpfs, device: tmpfs, o: "size=64k,mode=0700"}
