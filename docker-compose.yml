# SheetGauge with docker compose.
#   docker compose up --build                    # SQLite (WAL) in the sheetgauge-data volume
#   SHEETGAUGE_DATABASE_URL=postgresql+psycopg://sheetgauge:sheetgauge@db:5432/sheetgauge \
#     docker compose --profile postgres up --build  # app + PostgreSQL 15
# The admin key is printed in the app's log (docker compose logs app) unless
# SHEETGAUGE_ADMIN_KEY is set in the environment or an .env file.
services:
  app:
    build: .
    image: sheetgauge:0.1.0
    ports:
      - "127.0.0.1:${SHEETGAUGE_PORT:-8000}:8000"
    environment:
      SHEETGAUGE_HOST: 0.0.0.0
      SHEETGAUGE_PORT: "8000"
      SHEETGAUGE_DATA_DIR: /data
      SHEETGAUGE_ADMIN_KEY: ${SHEETGAUGE_ADMIN_KEY:-}
      # with --profile postgres: SHEETGAUGE_DATABASE_URL=postgresql+psycopg://sheetgauge:sheetgauge@db:5432/sheetgauge
      SHEETGAUGE_DATABASE_URL: ${SHEETGAUGE_DATABASE_URL:-}
      SHEETGAUGE_CAMERA_BACKEND: ${SHEETGAUGE_CAMERA_BACKEND:-sim}
      SHEETGAUGE_LASER_BACKEND: ${SHEETGAUGE_LASER_BACKEND:-sim}
      SHEETGAUGE_WORKERS: ${SHEETGAUGE_WORKERS:-2}
    volumes:
      - sheetgauge-data:/data
    depends_on:
      db:
        condition: service_healthy
        required: false  # only with --profile postgres
    restart: unless-stopped

  db:
    image: postgres:15-bookworm
    profiles: ["postgres"]
    environment:
      POSTGRES_USER: sheetgauge
      POSTGRES_PASSWORD: sheetgauge
      POSTGRES_DB: sheetgauge
    volumes:
      - sheetgauge-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U sheetgauge -d sheetgauge"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

volumes:
  sheetgauge-data:
  sheetgauge-pg:
