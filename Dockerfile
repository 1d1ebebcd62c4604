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
RUN pip install .

RUN useradd --create-home railstep && mkdir -p /logs && chown railstep /logs
USER railstep
ENTRYPOINT ["railstep"]
