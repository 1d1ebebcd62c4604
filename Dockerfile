# One image for every railstep service; compose picks the service by its command.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /opt/railstep
COPY pyproject.toml README.md ./
COPY schemas ./schemas
COPY services ./services
COPY robot_sim ./robot_sim
COPY operator_cli ./operator_cli
RUN pip install .

RUN useradd --create-home railstep && mkdir -p /logs && chown railstep /logs
USER railstep
ENTRYPOINT ["railstep"]
