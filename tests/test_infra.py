"""infra/: the Zenoh configs load, the ground-station units parse, and their router and server lines run."""

from __future__ import annotations

import configparser
import json
import re
import shlex

from shared.transport import zenoh_config
from tests.procs import REPO, free_port, start, stop, wait_line

UNITS = REPO / "infra" / "ground-station"


def _unit(name: str) -> configparser.ConfigParser:
    cp = configparser.ConfigParser(interpolation=None, strict=True)
    cp.optionxform = str  # systemd keys are case-sensitive
    cp.read_string((UNITS / name).read_text())
    return cp


def _env_file() -> dict[str, str]:
    out = {}
    for line in (UNITS / "ground-station.env").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            k, _, v = line.partition("=")
            out[k.strip()] = v.strip()
    return out


def _command(unit: str, env: dict[str, str]) -> list[str]:
    line = _unit(unit)["Service"]["ExecStart"]
    unknown = set(re.findall(r"\$\{(\w+)\}", line)) - set(env)
    assert not unknown, f"{unit} uses {unknown}, not set in ground-station.env"
    return shlex.split(re.sub(r"\$\{(\w+)\}", lambda m: env[m.group(1)], line))


def test_zenoh_configs_load():
    for name, mode in (("router.json5", "router"), ("client.json5", "client")):
        cfg = zenoh_config(mode, config_file=REPO / "infra" / "zenoh" / name)
        assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    cfg = zenoh_config("router", config_file=REPO / "infra" / "zenoh" / "router.json5")
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/0.0.0.0:7447"]


def test_units_parse_and_name_the_right_commands():
    env = _env_file()
    for unit in ("exploregs-router.service", "exploregs-server.service", "prefect-server.service",
                 "prefect-worker@.service"):
        cp = _unit(unit)
        assert cp["Service"]["EnvironmentFile"] == "/etc/exploregs/ground-station.env"
        assert cp["Install"]["WantedBy"] == "multi-user.target"
        _command(unit, env)
    assert _command("prefect-worker@.service", env)[1:5] == ["worker", "start", "--pool", env["EXPLOREGS_POOL"]]
    assert _command("prefect-server.service", env)[1:3] == ["server", "start"]


def test_router_and_server_unit_lines_run(tmp_path):
    """The units' own command lines, the binaries and folders swapped for this checkout and temp dirs."""
    port = free_port()
    env = dict(_env_file(), EXPLOREGS_LISTEN=f"tcp/127.0.0.1:{port}", EXPLOREGS_ROUTER=f"tcp/127.0.0.1:{port}",
               EXPLOREGS_STORE=str(tmp_path / "store"),
               EXPLOREGS_ZENOH_CONFIG=str(REPO / "infra" / "zenoh" / "router.json5"),
               PREFECT_API_URL=f"http://127.0.0.1:{free_port()}/api", PREFECT_HOME=str(tmp_path / "prefect"))
    unit_env = {k: v for k, v in env.items() if k.startswith("PREFECT_")}  # what EnvironmentFile= passes on
    cmds = {u: _command(u, env) for u in ("exploregs-router.service", "exploregs-server.service")}
    for cmd in cmds.values():
        assert cmd[0] == env["EXPLOREGS"]
    router = start(["exploregs", *cmds["exploregs-router.service"][1:]], tmp_path / "router.log")
    server = None
    try:
        wait_line(tmp_path / "router.log", "router ready", router, 30)
        server = start(["exploregs", *cmds["exploregs-server.service"][1:]], tmp_path / "server.out", unit_env)
        wait_line(tmp_path / "server.out", "server ready", server, 60)
        assert (tmp_path / "store" / "server.log").is_file()  # the unit's --log
        pub = start(["tests.wire_publisher", "--connect", f"tcp/127.0.0.1:{port}", "--dataset",
                     str(REPO / "exploregs" / "data" / "warehouse_flight"), "--frames", "4", "--no-wait",
                     "--out", str(tmp_path / "edge"), "--timeout", "60"], tmp_path / "pub.log")
        assert pub.wait(timeout=90) == 0, (tmp_path / "pub.log").read_text()[-2000:]
        assert len(list((tmp_path / "store" / "f1" / "d1" / "m1" / "images").iterdir())) == 4
    finally:
        if server is not None:
            stop(server)
        stop(router)
