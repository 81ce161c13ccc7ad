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
  worker:
    build: {context: .., dockerfile: docker/worker.Dockerfile}
    environment: *env
    depends_on:
      prestart: {condition: service_completed_successfully}
    deploy:
      resources:
        reservations:
          devices: [{driver: nvidia, count: 1, capabilities: [gpu]}]
