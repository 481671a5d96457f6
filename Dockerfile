# GenPlanner service image (CPU).  Plain `docker build` (no BuildKit features).
#
#   pip download -d wheels torch==2.13.0 .         # the CPU torch wheel + deps
#   docker build --build-arg BASE_IMAGE=python:3.11-slim -t genplanner .
#   docker run -p 8000:8000 genplanner
#
# The build installs only from ./wheels (--no-index): the image gets exactly the
# wheels in the context, and the build fails if that torch is a CUDA build.
ARG BASE_IMAGE=python:3.11-slim

FROM ${BASE_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
COPY wheels/ /wheels/
COPY pyproject.toml README.md /src/
COPY genplanner/ /src/genplanner/
COPY service/ /src/service/
RUN python3 -m venv /opt/venv \
 && /opt/venv/bin/pip install --no-index --find-links /wheels /src \
 && /opt/venv/bin/python -c "import torch, sys; sys.exit(1 if torch.version.cuda else 0)" \
 && find /opt/venv -name '__pycache__' -prune -exec rm -rf {} + \
 && rm -rf /opt/venv/lib/python3*/site-packages/torch/include /opt/venv/lib/python3*/site-packages/pip

FROM ${BASE_IMAGE}
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    PORT=8000 \
    GENPLANNER_HOST=0.0.0.0 \
    GENPLANNER_MODEL_STORE=/app/model_store \
    GENPLANNER_THREADS=2 \
    GENPLANNER_MAX_BATCH_ROWS=64 \
    GENPLANNER_MAX_WAIT_MS=2
COPY --from=build /opt/venv /opt/venv
COPY model_store/ /app/model_store/
# Convert every model for the default runtime (ONNX Runtime) now, into the store's
# cache, so a container starts from the cache instead of exporting (genplanner.runtimes).
RUN python -m genplanner.runtimes /app/model_store
RUN useradd --system --uid 10001 --home-dir /app genplanner
USER genplanner
WORKDIR /app
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=60s --retries=3 \
  CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('GENPLANNER_PORT', os.environ['PORT']), timeout=3)"]
# `exec` makes the server PID 1, so SIGTERM reaches uvicorn and in-flight requests drain.
# Mount another store with -v /path:/models -e GENPLANNER_MODEL_STORE=/models.
CMD ["sh", "-c", "export GENPLANNER_PORT=${GENPLANNER_PORT:-$PORT}; exec python -m service"]
