# Worker image: CUDA JAX; one worker process per GPU claims jobs from the database.
FROM nvidia/cuda:12.8.1-cudnn-runtime-ubuntu24.04
RUN apt-get update && apt-get install -y --no-install-recommends python3 python3-pip python3-venv \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
RUN python3 -m venv /venv
ENV PATH=/venv/bin:$PATH XLA_PYTHON_CLIENT_PREALLOCATE=false XLA_PYTHON_CLIENT_MEM_FRACTION=0.9
COPY pyproject.toml README.md ./
COPY core ./core
COPY service ./service
COPY planner_ui ./planner_ui
COPY migrations ./migrations
COPY alembic.ini ./
RUN pip install --no-cache-dir . "jax[cuda12]==0.10.2"
CMD ["sh", "-c", "exechoi worker --db \"$EXECHOI_DATABASE_URL\""]
