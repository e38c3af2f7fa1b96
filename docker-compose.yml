# The whole system on a farm's machine: a Zenoh router (zenohd), PostgreSQL, the base station
# as a client of the router, and two simulated vehicles that connect to it and wait for jobs.
#   AGBOT_ADMIN_TOKEN=... docker compose up
#   -> the API and its docs at http://localhost:8000/docs, the 3D view at http://localhost:8082
#   register sim01 and sim02 (POST /api/v1/vehicles), plan a job with vehicle_id sim01, start it:
#   the vehicle asks the base for the plan over Zenoh and drives it.
#   docker compose run demo   (the offline demo: the thesis's four-row example, then the chain)
services:
  zenohd:
    # the router; keep its version the eclipse-zenoh the image installs (pyproject.toml)
    image: eclipse/zenoh:1.10.2
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports:
      - "7447:7447"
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
      - --zenoh-connect
      - tcp/zenohd:7447
      - --viser-port
      - "8082"
    environment:
      AGBOT_ADMIN_TOKEN: ${AGBOT_ADMIN_TOKEN:?set AGBOT_ADMIN_TOKEN to 32 or more characters}
    ports:
      - "8000:8000"
      - "8082:8082"
    volumes:
      - server-data:/data
    depends_on:
      postgres:
        condition: service_healthy
      zenohd:
        condition: service_started
    restart: unless-stopped
  sim01: &sim
    build: .
    command:
      - agent
      - --connect
      - tcp/zenohd:7447
      - --farm
      - farm
      - --vehicle
      - sim01
      - --data-dir
      - /data/sim01
      - --wait-for-mission
      - "86400"
    volumes:
      - vehicle-data:/data
    depends_on:
      zenohd:
        condition: service_started
    # a finished mission ends the agent: it starts again and waits for the next job
    restart: unless-stopped
  sim02:
    <<: *sim
    command:
      - agent
      - --connect
      - tcp/zenohd:7447
      - --farm
      - farm
      - --vehicle
      - sim02
      - --data-dir
      - /data/sim02
      - --wait-for-mission
      - "86400"
  demo:
    build: .
    command:
      - demo
      - --offline
      - --out
      - /data/demo
      - --scenario
      - /app/vehicle_agent/sim/scenarios/fig7_17_four_rows.json
      - --field
      - /app/fields/nl_field_188.wkt
    volumes:
      - demo-data:/data
    profiles: ["demo"]
volumes:
  pg-data:
  server-data:
  vehicle-data:
  demo-data:
