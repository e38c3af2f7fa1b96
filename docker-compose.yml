# Until the base station exists this runs the headless demo; later issues add the server,
# the Zenoh router and the simulated vehicle as services.
services:
  demo:
    build: .
    command: ["demo", "--out", "/data/demo", "--scenario", "/app/scenarios/fig7_17_four_rows.json"]
    volumes:
      - demo-data:/data
volumes:
  demo-data:
