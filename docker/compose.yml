# PostgreSQL + API + one GPU worker. `prestart` runs the migrations once before the others.
services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: exechoi
      POSTGRES_PASSWORD: exechoi
      POSTGRES_DB: exechoi
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U exechoi"]
      interval: 5s
      retries: 10
  prestart:
    build: {context: .., dockerfile: docker/api.Dockerfile}
    command: ["exechoi", "db", "upgrade"]
    environment: &env
      EXECHOI_DATABASE_URL: postgresql+psycopg://exechoi:exechoi@db:5432/exechoi
    depends_on:
      db: {condition: service_healthy}
  api:
    build: {context: .., dockerfile: docker/api.Dockerfile}
    environment: *env
    ports: ["8000:8000"]
    depends_on:
      prestart: {condition: service_completed_successfully}
  # One worker process per GPU, each pinned to its card by device_ids (`count: 1` would give
  # every scaled replica the same first GPU). For a second GPU copy this service as worker-1
  # with device_ids: ["1"]. XLA memory policy: worker.Dockerfile (no preallocation, 90 %).
  worker:
    build: {context: .., dockerfile: docker/worker.Dockerfile}
    environment: *env
    depends_on:
      prestart: {condition: service_completed_successfully}
    deploy:
      resources:
        reservations:
          devices: [{driver: nvidia, device_ids: ["0"], capabilities: [gpu]}]
