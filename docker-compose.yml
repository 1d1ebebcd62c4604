# railstep across containers: one zenoh router, one container per service, all in client mode
# through the router with multicast scouting off.
#   RAILSTEP_API_TOKEN=$(openssl rand -hex 16) docker compose up, then
#   curl -X POST localhost:8000/target -H "Authorization: Bearer $RAILSTEP_API_TOKEN" \
#        -H 'content-type: application/json' -d '{"x": 0.3, "y": 0}'
# deploy/zenoh/docker-compose.secure.yml adds the router's authentication and access control.
x-service: &service
  image: railstep:latest
  build: .
  init: true
  restart: unless-stopped
  depends_on: [zenoh]


services:
  zenoh:
    # the router image of the same version as the eclipse-zenoh Python package (1.10.2)
    image: eclipse/zenoh:1.10.2
    init: true
    restart: unless-stopped
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports: ["7447:7447"]

  robot:
    <<: *service
    command: ["robot", "--mode", "client", "--connect", "tcp/zenoh:7447", "--no-multicast-scouting"]

  pattern-generator:
    <<: *service
    command: ["pattern-generator", "--mode", "client", "--connect", "tcp/zenoh:7447",
              "--no-multicast-scouting"]

  navigator:
    <<: *service
    command: ["navigator", "--mode", "client", "--connect", "tcp/zenoh:7447",
              "--no-multicast-scouting"]

  api:
    <<: *service
    command: ["api", "--host", "0.0.0.0", "--port", "8000", "--mode", "client", "--connect",
              "tcp/zenoh:7447", "--no-multicast-scouting"]
    ports: ["8000:8000"]
    environment:
      # off loopback every command needs this bearer token; the api refuses to start without
      RAILSTEP_API_TOKEN: ${RAILSTEP_API_TOKEN:?set RAILSTEP_API_TOKEN to the API bearer token}

  recorder:
    <<: *service
    command: ["recorder", "--log-dir", "/logs", "--mode", "client", "--connect",
              "tcp/zenoh:7447", "--no-multicast-scouting"]
    volumes: ["railstep-logs:/logs"]
    environment:
      LD_PRELOAD: libjemalloc.so.2  # installed in the image; see services/common/allocator.py

  foxglove:
    <<: *service
    # Foxglove WebSocket (live scene; Teleop steers): on the host's loopback only, as it
    # takes commands without a token
    command: ["foxglove", "--host", "0.0.0.0", "--port", "8765", "--mode", "client", "--connect",
              "tcp/zenoh:7447", "--no-multicast-scouting"]
    ports: ["127.0.0.1:8765:8765"]

volumes:
  railstep-logs:
