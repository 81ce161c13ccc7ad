# API image: the FastAPI service (no JAX work happens in the HTTP handlers).
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY core ./core
COPY service ./service
COPY planner_ui ./planner_ui
COPY migrations ./migrations
COPY alembic.ini ./
RUN pip install --no-cache-dir .
EXPOSE 8000
CMD ["exechoi", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0", "--no-demo"]
