# railstep across containers: one zenoh router, one container per service, all in client mode
# through the router with multicast scouting off, every one authenticated by its own password
# and held to the ACL of deploy/zenoh/router.json5; published on the host's loopback only.
#   RAILSTEP_API_TOKEN=$(openssl rand -hex 16) docker compose up, then
#   curl -X POST localhost:8000/target -H "Authorization: Bearer $RAILSTEP_API_TOKEN" \
#        -H 'content-type: application/json' -d '{"x": 0.3, "y": 0}'
# The secrets service writes the passwords into the railstep-secrets volume on first start
# (deploy/zenoh/make_secrets.py; kept afterwards). Exposing to a network is an override:
#   docker compose --env-file deploy/expose.env up   (publishes on 0.0.0.0; read it first)
x-service: &service
  image: railstep:latest
  build: .
  init: true
  restart: unless-stopped
  depends_on:
    zenoh: { condition: service_healthy }
  volumes: ["railstep-secrets:/etc/railstep/zenoh/secrets:ro"]

services:
  secrets:
    image: railstep:latest
    build: .
    # once: the router's dictionary and one client config per user, mode 0600, owned by the
    # image's railstep user; an existing set is kept (--keep), so restarts change nothing
    entrypoint: ["python", "/opt/railstep/deploy/zenoh/make_secrets.py"]
    command: ["--out", "/secrets", "--keep"]
    volumes: ["railstep-secrets:/secrets"]
    restart: "no"

  zenoh:
    # the router image of the same version as the eclipse-zenoh Python package (1.10.2)
    image: eclipse/zenoh:1.10.2
    init: true
    restart: unless-stopped
    command: ["-c", "/etc/railstep/zenoh/router.json5"]
    volumes:
      - "./deploy/zenoh/router.json5:/etc/railstep/zenoh/router.json5:ro"
      - "railstep-secrets:/etc/railstep/zenoh/secrets:ro"
    ports: ["${RAILSTEP_PUBLISH_ADDR:-127.0.0.1}:7447:7447"]
    depends_on:
      secrets: { condition: service_completed_successfully }
    healthcheck:
      test: ["CMD-SHELL", "nc -z 127.0.0.1 7447"]
      interval: 5s
      timeout: 3s
      retries: 10

  robot:
    <<: *service
    command: ["robot", "--mode", "client", "--connect", "tcp/zenoh:7447", "--no-multicast-scouting"]
    environment: { ZENOH_CONFIG: /etc/railstep/zenoh/secrets/robot.json5 }

  pattern-generator:
    <<: *service
    command: ["pattern-generator", "--mode", "client", "--connect", "tcp/zenoh:7447",
              "--no-multicast-scouting"]
    environment: { ZENOH_CONFIG: /etc/railstep/zenoh/secrets/pattern-generator.json5 }

  navigator:
    <<: *service
    command: ["navigator", "--mode", "client", "--connect", "tcp/zenoh:7447",
              "--no-multicast-scouting"]
    environment: { ZENOH_CONFIG: /etc/railstep/zenoh/secrets/navigator.json5 }

  api:
    <<: *service
    command: ["api", "--host", "0.0.0.0", "--port", "8000", "--mode", "client", "--connect",
              "tcp/zenoh:7447", "--no-multicast-scouting"]
    ports: ["${RAILSTEP_PUBLISH_ADDR:-127.0.0.1}:8000:8000"]
    environment:
      ZENOH_CONFIG: /etc/railstep/zenoh/secrets/api.json5
      PYTHONMALLOC: malloc  # memory comes back after a connection flood; see services/common/allocator.py
      # off loopback every command needs this bearer token; the api refuses to start without
      RAILSTEP_API_TOKEN: ${RAILSTEP_API_TOKEN:?set RAILSTEP_API_TOKEN to the API bearer token}
    # /health answers 200 once the robot, pattern generator, navigator and recorder are alive
    # on the bus: the whole stack's health, through the router's authentication and ACL
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 6

  recorder:
    <<: *service
    command: ["recorder", "--log-dir", "/logs", "--mode", "client", "--connect",
              "tcp/zenoh:7447", "--no-multicast-scouting"]
    volumes: ["railstep-logs:/logs", "railstep-secrets:/etc/railstep/zenoh/secrets:ro"]
    environment:
      ZENOH_CONFIG: /etc/railstep/zenoh/secrets/recorder.json5
      LD_PRELOAD: libjemalloc.so.2  # installed in the image; see services/common/allocator.py

  foxglove:
    <<: *service
    # Foxglove WebSocket (live scene; Teleop steers): on the host's loopback only, as it
    # takes commands without a token (deploy/expose.env does not change that)
    command: ["foxglove", "--host", "0.0.0.0", "--port", "8765", "--mode", "client", "--connect",
              "tcp/zenoh:7447", "--no-multicast-scouting"]
    ports: ["127.0.0.1:8765:8765"]
    environment: { ZENOH_CONFIG: /etc/railstep/zenoh/secrets/foxglove.json5 }

volumes:
  railstep-logs:
  railstep-secrets:
