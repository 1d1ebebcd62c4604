# docker-compose.yml with the bus and the api secured: an override, applied on top of it.
#   sudo python3 deploy/zenoh/make_secrets.py --uid 1000  # once: deploy/zenoh/secrets/, owned
#                                                        # by the image's railstep user
#   export RAILSTEP_API_TOKEN=$(python -c 'import secrets; print(secrets.token_urlsafe(32))')
#   docker compose -f docker-compose.yml -f deploy/zenoh/docker-compose.secure.yml up
# Paths are relative to the project directory (the first file's). deploy/zenoh/README.md
# explains the users, the ACL and how to add TLS.
x-zenoh-files: &zenoh-files "./deploy/zenoh:/etc/railstep/zenoh:ro"

services:
  zenoh:
    command: ["-c", "/etc/railstep/zenoh/router.json5"]
    volumes: [*zenoh-files]
    # the base file publishes 7447: every connection must authenticate now, but drop that
    # port there if no client outside the compose network needs the router

  robot:
    environment: { ZENOH_CONFIG: /etc/railstep/zenoh/secrets/robot.json5 }
    volumes: [*zenoh-files]

  pattern-generator:
    environment: { ZENOH_CONFIG: /etc/railstep/zenoh/secrets/pattern-generator.json5 }
    volumes: [*zenoh-files]

  navigator:
    environment: { ZENOH_CONFIG: /etc/railstep/zenoh/secrets/navigator.json5 }
    volumes: [*zenoh-files]

  api:
    environment:
      ZENOH_CONFIG: /etc/railstep/zenoh/secrets/api.json5
      # required: the api listens on 0.0.0.0 and refuses to start without a token (exit 2)
      RAILSTEP_API_TOKEN: ${RAILSTEP_API_TOKEN:?set RAILSTEP_API_TOKEN}
    volumes: [*zenoh-files]

  recorder:
    environment: { ZENOH_CONFIG: /etc/railstep/zenoh/secrets/recorder.json5 }
    volumes: [*zenoh-files]  # merged with the base file's railstep-logs volume

  foxglove:
    environment: { ZENOH_CONFIG: /etc/railstep/zenoh/secrets/foxglove.json5 }
    volumes: [*zenoh-files]
