"""docker-compose.yml and the Dockerfile, checked against the repository (no engine runs here)."""

from pathlib import Path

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
    for name, svc in compose["services"].items():
        assert (REPO / svc.get("build", ".") / "Dockerfile").is_file(), name
        args = build_parser().parse_args(svc["command"])  # the entrypoint is `agbot`
        assert args.command == "demo"
        scenario = Path(args.scenario)
        assert scenario.is_absolute() and scenario.parts[:2] == ("/", "app")
        assert (REPO / Path(*scenario.parts[2:])).is_file()
        assert args.field is not None and _in_image(args.field).is_file(), args.field
        for vol in svc.get("volumes", []):
            assert vol.split(":")[0] in compose.get("volumes", {}), vol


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
