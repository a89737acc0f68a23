"""docker-compose.yml and the Dockerfile: no engine runs here, so check what can be
checked: the file parses, every component is a valid ``moomdp`` invocation, the run
is complete and everything meets at the router."""

from pathlib import Path

import yaml

from moomdp.app.cli import config_from_args, parser

ROOT = Path(__file__).resolve().parents[1]


def test_compose_file_runs_a_complete_valid_run():
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    assert services["router"]["image"].startswith("eclipse/zenoh:")
    parsed = {}
    for name, service in services.items():
        if name == "router":
            continue
        assert service["build"] == "."
        args = parser().parse_args(service["command"])
        assert args.connect == ["tcp/router:7447"] and args.run_id == "goldmine"
        parsed[name] = args
    assert [a.command for a in parsed.values()].count("orchestrator") == 1
    assert [a.command for a in parsed.values()].count("env-server") == 1
    orch = next(a for a in parsed.values() if a.command == "orchestrator")
    config = config_from_args(orch)
    agents = sorted(a.agent for a in parsed.values() if a.command == "agent")
    assert agents == sorted(config.agent_ids)
    assert orch.out == Path("/out") and any(v.endswith(":/out") for v in services["orchestrator"]["volumes"])


def test_dockerfile_installs_every_package_and_runs_the_cli():
    text = (ROOT / "Dockerfile").read_text()
    for package in ("moomdp", "env_server", "agent_node", "orchestrator"):
        assert f"COPY {package} ./{package}" in text
    assert 'ENTRYPOINT ["moomdp"]' in text and text.startswith("# ") and "FROM python:3.11" in text
    assert "COPY pyproject.toml setup.py" in text  # setup.py builds the kernels compiled ahead of time


def test_certificates_for_an_address_carry_it_as_an_ip_entry(tmp_path):
    import subprocess

    for host, entry in [("127.0.0.1", "IP Address:127.0.0.1"), ("localhost", "DNS:localhost")]:
        subprocess.run(["bash", str(ROOT / "deploy" / "make-certs.sh"), str(tmp_path), host], check=True)
        san = subprocess.run(
            ["openssl", "x509", "-in", str(tmp_path / "router.pem"), "-noout", "-ext", "subjectAltName"],
            capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
        assert san.split("\n")[1].strip() == entry
