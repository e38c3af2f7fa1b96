# The demo: the thesis's four-row example, then the whole mission chain (an embedded Zenoh
# router, the base station's bridge and a simulated vehicle) on a real field. The REST server
# and the UI arrive as services with their own issues.
services:
  demo:
    build: .
    command:
      - demo
      - --out
      - /data/demo
      - --scenario
      - /app/scenarios/fig7_17_four_rows.json
      - --field
      - /app/fields/nl_field_188.wkt
    volumes:
      - demo-data:/data
volumes:
  demo-data:
