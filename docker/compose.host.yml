# Every service on the host's network with every endpoint on 127.0.0.1 (the default ports), so that
# no traffic crosses a Docker bridge's private addresses: for a machine whose only network is its
# loopback (and the package registries), as tests/system/test_compose_real.py runs it.
#
#   docker-compose -f docker-compose.yml -f docker/compose.local-router.yml -f docker/compose.host.yml up --exit-code-from recorder
version: "3.8"

x-loopback: &loopback
  network_mode: host
  environment:
    ROOST_ZENOH: tcp/127.0.0.1:7447
    ROOST_GUIDANCE_UDP: 127.0.0.1:14560
    ROOST_DRONE_UDP: 127.0.0.1:14540
    ROOST_GCS_UDP: 127.0.0.1:14550

services:
  zenoh: *loopback
  recorder: *loopback
  guidance: *loopback
  aircraft: *loopback
  drone: *loopback
  gcs: *loopback
