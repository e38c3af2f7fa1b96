# The base station on PostgreSQL with its embedded Zenoh router, and the demo (the thesis's
# four-row example, then the whole mission chain on a real field in one process).
#   docker compose up server   -> http://localhost:8000/docs, Zenoh on tcp/localhost:7447
#   docker compose run demo
services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_DB: agbot
      POSTGRES_HOST_AUTH_METHOD: trust
    volumes:
      - pg-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "postgres", "-d", "agbot"]
      interval: 2s
      retries: 30
  server:
    build: .
    command:
      - server
      - --host
      - 0.0.0.0
      - --port
      - "8000"
      - --data-dir
      - /data/server
      - --db
      - postgresql+psycopg://postgres@postgres:5432/agbot
      - --zenoh-listen
      - tcp/0.0.0.0:7447
    environment:
      AGBOT_ADMIN_TOKEN: ${AGBOT_ADMIN_TOKEN:-change-me}
    ports:
      - "8000:8000"
      - "7447:7447"
    volumes:
      - server-data:/data
    depends_on:
      postgres:
        condition: service_healthy
  demo:
    build: .
    command:
      - demo
      - --offline
      - --out
      - /data/demo
      - --scenario
      - /app/scenarios/fig7_17_four_rows.json
      - --field
      - /app/fields/nl_field_188.wkt
    volumes:
      - demo-data:/data
volumes:
  pg-data:
  server-data:
  demo-data:
