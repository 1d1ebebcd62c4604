# One image for every railstep service; compose picks the service by its command.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
# jemalloc for the recorder (compose preloads it there): glibc's malloc fragments under its
# many-threads pattern and its memory creeps (services/common/allocator.py)
RUN apt-get update && apt-get install -y --no-install-recommends libjemalloc2 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/railstep
COPY pyproject.toml README.md ./
COPY planar ./planar
COPY schemas ./schemas
COPY services ./services
COPY robot_sim ./robot_sim
COPY operator_cli ./operator_cli
# the router's ACL and the client templates: compose's secrets service runs make_secrets.py
COPY deploy/zenoh ./deploy/zenoh
RUN pip install .

# /secrets: a fresh named volume mounted there takes this owner (the secrets service writes it)
RUN useradd --create-home railstep && mkdir -p /logs /secrets && chown railstep /logs /secrets
USER railstep
ENTRYPOINT ["railstep"]
