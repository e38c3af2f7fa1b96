"""docker-compose.yml and the Dockerfile, checked against the repository (no engine runs here)."""

from pathlib import Path
from typing import Any

import yaml

from agbot.cli import build_parser

REPO = Path(__file__).resolve().parents[1]


def _in_image(path: str) -> Path:
    """The repository file that the Dockerfile's COPY lines put at `path` (under /app)."""
    rel = Path(path).relative_to("/app")
    for line in (REPO / "Dockerfile").read_text().splitlines():
        if line.startswith("COPY "):
            *srcs, dest = line.split()[1:]
            d = Path(dest)
            if len(srcs) == 1 and rel.parts[: len(d.parts)] == d.parts:
                return REPO / srcs[0] / Path(*rel.parts[len(d.parts) :])
    return REPO / rel


def test_compose_services_build_and_run_agbot():
    compose = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    assert compose["services"], "no services"
    built = {n: s for n, s in compose["services"].items() if "build" in s}
    assert {"demo", "server"} <= set(built)
    for name, svc in built.items():
        assert (REPO / svc.get("build", ".") / "Dockerfile").is_file(), name
        args = build_parser().parse_args(svc["command"])  # the entrypoint is `agbot`
        if args.command == "demo":
            scenario = Path(args.scenario)
            assert scenario.is_absolute() and scenario.parts[:2] == ("/", "app")
            assert (REPO / Path(*scenario.parts[2:])).is_file()
            assert args.field is not None and _in_image(args.field).is_file(), args.field
        for dep in svc.get("depends_on", {}):
            assert dep in compose["services"], (name, dep)
        for vol in svc.get("volumes", []):
            assert vol.split(":")[0] in compose.get("volumes", {}), vol


def test_the_compose_server_settings_are_valid_and_reach_its_database():
    """The server service's options make valid settings; its database is the compose
    PostgreSQL service's, its Zenoh router listens on the port it publishes."""
    from agbot.cli.server import server_settings

    compose = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    svc = compose["services"]["server"]
    s = server_settings(build_parser().parse_args(svc["command"]))
    assert s.database_url.startswith("postgresql+psycopg://")
    host = s.database_url.split("@", 1)[1].split(":", 1)[0]
    assert host in compose["services"] and host in svc["depends_on"]
    assert compose["services"][host]["environment"]["POSTGRES_DB"] == s.database_url.rsplit("/")[-1]
    assert f"{s.port}:{s.port}" in svc["ports"] and s.host == "0.0.0.0"
    assert f"{s.viser_port}:{s.viser_port}" in svc["ports"]
    # a client of the compose router, not a router of its own
    from server.app import zenoh_endpoints

    ep = zenoh_endpoints(s)
    assert ep.mode == "client" and ep.connect == [_router_endpoint(compose)]
    assert "zenohd" in svc["depends_on"]


def _router_endpoint(compose: dict[str, Any]) -> str:
    """tcp/zenohd:PORT: where the zenohd service listens (and publishes)."""
    router = compose["services"]["zenohd"]
    assert router["image"].startswith("eclipse/zenoh:")
    listen = router["command"][router["command"].index("--listen") + 1]
    port = listen.rsplit(":", 1)[1]
    assert f"{port}:{port}" in router["ports"]
    return f"tcp/zenohd:{port}"


def test_the_compose_vehicles_connect_to_the_router_each_as_itself() -> None:
    from agbot.cli.agent import agent_options

    compose = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    agents = {
        n: build_parser().parse_args(svc["command"])
        for n, svc in compose["services"].items()
        if svc.get("command", [None])[0] == "agent"
    }
    assert len(agents) >= 2
    for name, args in agents.items():
        opts = agent_options(args)
        assert opts.vehicle == name and opts.platform == "sim" and opts.sim_mission is None
        assert opts.endpoints.connect == [_router_endpoint(compose)]
        assert opts.wait_for_mission_s >= 3600  # it waits for a job, not a minute
        assert opts.data_dir.parts[:2] == ("/", "data") and opts.data_dir.name == name
        assert compose["services"][name]["restart"] == "unless-stopped"
    assert len({a.data_dir for a in agents.values()}) == len(agents)


def test_dockerfile_copies_what_exists():
    for line in (REPO / "Dockerfile").read_text().splitlines():
        if line.startswith("COPY "):
            for src in line.split()[1:-1]:
                assert (REPO / src).exists(), src
    assert 'ENTRYPOINT ["agbot"]' in (REPO / "Dockerfile").read_text()


def test_dockerfile_copies_every_package_of_the_distribution():
    import tomllib

    include = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"
    ]["find"]["include"]
    copied = {
        line.split()[1]
        for line in (REPO / "Dockerfile").read_text().splitlines()
        if line.startswith("COPY ")
    }
    for pattern in include:
        assert pattern.rstrip("*") in copied, pattern
