# The fleet in containers: router, world, leader, recorder and 4 agents, one container each.
#
# One host:
#   cd deploy
#   docker compose --env-file fleet.env build
#   docker compose --env-file fleet.env --profile host-a --profile host-b up
#
# Two hosts: the router runs on both. The profile host-a holds world, leader and recorder, and
# host-b holds the agents:
#   host A:  docker compose --env-file fleet.env --profile host-a up
#   host B:  docker compose --env-file fleet.env --profile host-b up   (DFCOA_ROUTER_NAME=b)
# podman compose takes the same files and options.
#
# Every command is its systemd unit's ExecStart= (systemd/*.service), word for word, with
# %i replaced by the agent's id. compose fills in ${...} from fleet.env; systemd does the same.
# tests/system/test_deploy_netns.py checks that they stay equal.
#
# Host side, next to this file (deploy/README.md, "Containers"):
#   secrets/                 the fleet's secrets directory, owned by uid 10001 (the image's dfcoa user)
#   router-a.json5           the router's config (router-b.json5 on host B)
#   scenarios/               scenario files, if DFCOA_SCENARIO names a file in /etc/dfcoa/scenarios
#   runs/                    the recorder's run directories, owned by uid 10001
#
# Every container uses the host's network. As under systemd, the roles reach the router on
# loopback (DFCOA_ENDPOINT); only the router listens beyond the host (router-a.json5).

name: dfcoa

x-role: &role
  image: localhost/dfcoa-net:latest
  build:
    context: ..
    dockerfile: deploy/Containerfile
  network_mode: host
  init: true
  read_only: true
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
  tmpfs: ["/tmp"]
  mem_limit: 1g
  pids_limit: 256
  ulimits:
    nofile: 4096
  stop_grace_period: 30s

# a role: a client of its host's router
x-client: &client
  <<: *role
  depends_on: [router]
  restart: on-failure:5

# the compiled numba kernels and matplotlib's cache, seeded from the image (Containerfile)
x-cache: &cache cache:/var/cache/dfcoa
x-fleet: &fleet ./secrets/fleet.json:/etc/dfcoa/secrets/fleet.json:ro
x-scenarios: &scenarios ./scenarios:/etc/dfcoa/scenarios:ro

services:
  router:
    <<: *role
    pids_limit: 512
    ulimits:
      nofile: 65536
    restart: on-failure
    # Not ca.key: keep it off the hosts (deploy/README.md).
    volumes:
      - *cache
      - ./secrets:/etc/dfcoa/secrets:ro
      - ./router-${DFCOA_ROUTER_NAME}.json5:/etc/dfcoa/router-${DFCOA_ROUTER_NAME}.json5:ro
    command: /opt/dfcoa-net/bin/dfcoa-net --log-level ${DFCOA_LOG_LEVEL} router --listen ${DFCOA_ENDPOINT} --lease-s ${DFCOA_LEASE_S} --secrets ${DFCOA_SECRETS} --name ${DFCOA_ROUTER_NAME} --zenoh-config /etc/dfcoa/router-${DFCOA_ROUTER_NAME}.json5

  world:
    <<: *client
    profiles: [host-a]
    # The world is the mission: it is not restarted (its systemd unit restarts it only after
    # exit 3, the fleet not up within 60 s).
    restart: "no"
    volumes:
      - *cache
      - *scenarios
      - *fleet
      - ./secrets/identities/world.json:/etc/dfcoa/secrets/identities/world.json:ro
    command: /opt/dfcoa-net/bin/dfcoa-net --log-level ${DFCOA_LOG_LEVEL} world --connect ${DFCOA_ENDPOINT} --scenario ${DFCOA_SCENARIO} --agents ${DFCOA_AGENTS} --fleet ${DFCOA_FLEET} --mode ${DFCOA_MODE} --speed ${DFCOA_SPEED} --lease-s ${DFCOA_LEASE_S} --secrets ${DFCOA_SECRETS} --identity world

  leader:
    <<: *client
    profiles: [host-a]
    volumes:
      - *cache
      - *scenarios
      - *fleet
      - ./secrets/identities/leader.json:/etc/dfcoa/secrets/identities/leader.json:ro
    command: /opt/dfcoa-net/bin/dfcoa-net --log-level ${DFCOA_LOG_LEVEL} leader --connect ${DFCOA_ENDPOINT} --scenario ${DFCOA_SCENARIO} --agents ${DFCOA_AGENTS} --fleet ${DFCOA_FLEET} --mode ${DFCOA_MODE} --lease-s ${DFCOA_LEASE_S} --secrets ${DFCOA_SECRETS} --identity leader

  recorder:
    <<: *client
    profiles: [host-a]
    mem_limit: 2g
    # It writes the run directory at the end (up waits 120 s for that).
    stop_grace_period: 180s
    volumes:
      - *cache
      - *scenarios
      - *fleet
      - ./secrets/identities/recorder.json:/etc/dfcoa/secrets/identities/recorder.json:ro
      - ./runs:/var/lib/dfcoa/runs
    command: /opt/dfcoa-net/bin/dfcoa-net --log-level ${DFCOA_LOG_LEVEL} record --connect ${DFCOA_ENDPOINT} --scenario ${DFCOA_SCENARIO} --agents ${DFCOA_AGENTS} --fleet ${DFCOA_FLEET} --mode ${DFCOA_MODE} --lease-s ${DFCOA_LEASE_S} --secrets ${DFCOA_SECRETS} --identity recorder --out ${DFCOA_RUNS}/${DFCOA_RUN} --resume

  # One service per agent, agent-N for id N (as many as DFCOA_AGENTS). The checkpoint lives in
  # a tmpfs of its own, so the next mission never resumes from this one's. A restarted
  # container starts without it: the agent then starts from the initial pose.
  agent-1:
    <<: *client
    profiles: [host-b]
    tmpfs: ["/tmp", "/run/dfcoa/agent-1:uid=10001,gid=10001,mode=0700"]
    volumes:
      - *cache
      - *scenarios
      - *fleet
      - ./secrets/identities/agent-1.json:/etc/dfcoa/secrets/identities/agent-1.json:ro
    command: /opt/dfcoa-net/bin/dfcoa-net --log-level ${DFCOA_LOG_LEVEL} agent --id 1 --connect ${DFCOA_ENDPOINT} --scenario ${DFCOA_SCENARIO} --agents ${DFCOA_AGENTS} --fleet ${DFCOA_FLEET} --mode ${DFCOA_MODE} --speed ${DFCOA_SPEED} --lease-s ${DFCOA_LEASE_S} --secrets ${DFCOA_SECRETS} --identity agent-1 --checkpoint /run/dfcoa/agent-1/checkpoint.json --resume

  agent-2:
    <<: *client
    profiles: [host-b]
    tmpfs: ["/tmp", "/run/dfcoa/agent-2:uid=10001,gid=10001,mode=0700"]
    volumes:
      - *cache
      - *scenarios
      - *fleet
      - ./secrets/identities/agent-2.json:/etc/dfcoa/secrets/identities/agent-2.json:ro
    command: /opt/dfcoa-net/bin/dfcoa-net --log-level ${DFCOA_LOG_LEVEL} agent --id 2 --connect ${DFCOA_ENDPOINT} --scenario ${DFCOA_SCENARIO} --agents ${DFCOA_AGENTS} --fleet ${DFCOA_FLEET} --mode ${DFCOA_MODE} --speed ${DFCOA_SPEED} --lease-s ${DFCOA_LEASE_S} --secrets ${DFCOA_SECRETS} --identity agent-2 --checkpoint /run/dfcoa/agent-2/checkpoint.json --resume

  agent-3:
    <<: *client
    profiles: [host-b]
    tmpfs: ["/tmp", "/run/dfcoa/agent-3:uid=10001,gid=10001,mode=0700"]
    volumes:
      - *cache
      - *scenarios
      - *fleet
      - ./secrets/identities/agent-3.json:/etc/dfcoa/secrets/identities/agent-3.json:ro
    command: /opt/dfcoa-net/bin/dfcoa-net --log-level ${DFCOA_LOG_LEVEL} agent --id 3 --connect ${DFCOA_ENDPOINT} --scenario ${DFCOA_SCENARIO} --agents ${DFCOA_AGENTS} --fleet ${DFCOA_FLEET} --mode ${DFCOA_MODE} --speed ${DFCOA_SPEED} --lease-s ${DFCOA_LEASE_S} --secrets ${DFCOA_SECRETS} --identity agent-3 --checkpoint /run/dfcoa/agent-3/checkpoint.json --resume

  agent-4:
    <<: *client
    profiles: [host-b]
    tmpfs: ["/tmp", "/run/dfcoa/agent-4:uid=10001,gid=10001,mode=0700"]
    volumes:
      - *cache
      - *scenarios
      - *fleet
      - ./secrets/identities/agent-4.json:/etc/dfcoa/secrets/identities/agent-4.json:ro
    command: /opt/dfcoa-net/bin/dfcoa-net --log-level ${DFCOA_LOG_LEVEL} agent --id 4 --connect ${DFCOA_ENDPOINT} --scenario ${DFCOA_SCENARIO} --agents ${DFCOA_AGENTS} --fleet ${DFCOA_FLEET} --mode ${DFCOA_MODE} --speed ${DFCOA_SPEED} --lease-s ${DFCOA_LEASE_S} --secrets ${DFCOA_SECRETS} --identity agent-4 --checkpoint /run/dfcoa/agent-4/checkpoint.json --resume

volumes:
  cache:
