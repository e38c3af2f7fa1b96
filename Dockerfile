# The agbot distribution on a slim Python; `docker compose up demo` runs the simulated job.
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY agbot ./agbot
COPY protocol ./protocol
COPY geo ./geo
COPY planner ./planner
COPY vehicle_agent ./vehicle_agent
COPY viz ./viz
COPY transport ./transport
COPY server ./server
COPY web ./web
COPY tests/data/fields ./fields
RUN pip install --no-cache-dir .
ENV MPLBACKEND=Agg AGBOT_WEB_DIR=/app/web
ENTRYPOINT ["agbot"]
