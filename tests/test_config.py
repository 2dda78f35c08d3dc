"""The settings tree: every field documented in the help of each command that takes it, config.json read
back strictly, ``--config`` + flags, and a run's config.json rerunning to the same outputs."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import fields, replace
from pathlib import Path

import pytest

from edge.config import CLI_EXCLUDE as AGENT_FLAGS_ELSEWHERE
from edge.config import SIM_EXCLUDE, AgentConfig, VocabConfig
from edge.sim.config import MissionConfig
from exploregs.cli import main
from flows.config import CLI_EXCLUDE as STATION_FLAGS_ELSEWHERE
from flows.config import StationConfig
from server.align.config import AlignConfig
from server.config import MISSION_RUN_DEFAULTS, MISSION_RUN_EXCLUDE, ONBOARD_RUN_DEFAULTS, RunConfig
from server.splat.config import TrainConfig
from shared.config import _show, flag, from_dict, leaves, read_config, to_dict, write_config
from shared.errors import InputError
from shared.selection import SelectConfig
from tests.contract import check_contract
from tests.synthetic import make_plane_dataset

COMMANDS = [("select", SelectConfig, (), {}), ("align", AlignConfig, (), {}), ("train", TrainConfig, (), {}),
            ("run", RunConfig, ("dataset",), {}), ("demo", RunConfig, ("dataset",), {}),
            ("reprocess", RunConfig, ("dataset", "engine"), {}),
            ("server", StationConfig, STATION_FLAGS_ELSEWHERE, {}),
            ("server", RunConfig, MISSION_RUN_EXCLUDE, MISSION_RUN_DEFAULTS),
            ("edge", AgentConfig, AGENT_FLAGS_ELSEWHERE, {}),
            ("edge", MissionConfig, SIM_EXCLUDE, {}),  # the simulated flight, as simulate takes it
            ("edge", RunConfig, MISSION_RUN_EXCLUDE, ONBOARD_RUN_DEFAULTS),  # edge --local
            ("simulate", MissionConfig, (), {}), ("vocab train", VocabConfig, (), {})]


def _squash(text: str) -> str:
    return "".join(text.split())


def _help(command: str, capsys) -> str:  # noqa: ANN001
    with pytest.raises(SystemExit):
        main([*command.split(), "--help"])
    return capsys.readouterr().out


@pytest.mark.parametrize("command,cls,exclude,defaults", COMMANDS,
                         ids=[f"{c[0].replace(' ', '-')}-{c[1].__name__}" for c in COMMANDS])
def test_every_setting_is_in_the_help_with_its_meaning_and_default(command, cls, exclude, defaults, capsys):
    import re

    raw = _help(command, capsys)
    options = raw.index("options:")
    n = 0
    for path, _tp, default, doc in leaves(cls):
        if path in exclude or any(path.startswith(e + ".") for e in exclude):
            continue
        assert doc, f"{cls.__name__}.{path} has no docstring"
        # the flag itself, not a longer one it begins (--spool of --spool-max-mb), after the usage lines
        m = re.compile(re.escape(flag(path)) + r"(?![\w.-])").search(raw, options)
        assert m, f"{command} --help lacks {flag(path)}"
        after = _squash(raw[m.start():])
        assert 0 <= after.find(_squash(doc)) < 300, f"{command} --help: {flag(path)} lacks its meaning {doc!r}"
        shown = defaults.get(path, default)
        want = "(required" if shown is dataclasses.MISSING else f"(default: {_show(shown)})"
        assert _squash(want) in after[:len(_squash(doc)) + 400], (command, path)
        n += 1
    assert n >= 6
    assert "--config" in raw or command == "vocab train"  # a vocabulary file's meta records its settings


def test_the_mission_commands_run_with_the_defaults_their_help_shows(tmp_path):
    """``server`` and ``edge --local`` build their RunConfig from the same flags and shown defaults; a flag given
    changes that setting alone, and a run setting without ``--local`` is refused by name."""
    from exploregs.cli import build_parser
    from server.config import mission_run_config
    from shared.config import override

    p = build_parser()
    server = p.parse_args(["server", "--connect", "tcp/127.0.0.1:1", "--store", "s"])
    assert mission_run_config(server) == override(RunConfig(), MISSION_RUN_DEFAULTS)
    edge = ["edge", "--local", "--replay", "m", "--out", "o"]
    assert mission_run_config(p.parse_args(edge), ONBOARD_RUN_DEFAULTS) == override(RunConfig(), ONBOARD_RUN_DEFAULTS)
    got = mission_run_config(p.parse_args([*edge, "--train.iterations", "7", "--no-align.solver.robust",
                                           "--engine", "prefect"]), ONBOARD_RUN_DEFAULTS)
    assert got == override(RunConfig(), {**ONBOARD_RUN_DEFAULTS, "train.iterations": 7,
                                         "align.solver.robust": False, "engine": "prefect"})
    assert main(["edge", "--replay", "m", "--out", str(tmp_path / "o"), "--connect", "tcp/127.0.0.1:1",
                 "--train.iterations", "7"]) == 2
    assert not (tmp_path / "o").exists()


def test_to_flags_remakes_the_settings():
    """``demo --fleet`` hands its settings to ``exploregs server`` as flags: they parse back to the same tree."""
    from exploregs.cli import build_parser
    from server.config import mission_run_config
    from shared.config import override, to_flags

    base = override(RunConfig(), MISSION_RUN_DEFAULTS)
    cfg = override(base, {"select.strategy": "swin-3", "align.max_size": None, "align.solver.robust": False,
                          "train.background": (0.5, 0.5, 0.5), "train.iterations": 11, "engine": "local"})
    argv = to_flags(cfg, base, MISSION_RUN_EXCLUDE)
    assert len(argv) == 2 * 5 + 1 + 2  # five valued flags, one switch, one tuple of three
    args = build_parser().parse_args(["server", "--connect", "tcp/127.0.0.1:1", "--store", "s", *argv])
    assert mission_run_config(args) == cfg and to_flags(base, base) == []


@pytest.mark.parametrize("root,least", [(RunConfig, 9), (MissionConfig, 10), (AgentConfig, 11),
                                        (StationConfig, 10)], ids=["run", "mission", "agent", "station"])
def test_every_dataclass_of_the_tree_documents_its_fields(root, least):
    from shared.config import _hints, _is_config, field_docs

    todo, seen = [root], set()
    while todo:
        cls = todo.pop()
        seen.add(cls)
        docs = field_docs(cls)
        for f in fields(cls):
            assert docs.get(f.name), f"{cls.__name__}.{f.name} has no docstring"
            tp = _hints(cls)[f.name]
            if _is_config(tp) and tp not in seen:
                todo.append(tp)
    # run, select, selector, align (+5 parts), train; mission, camera, planner (+4 parts), vehicle (+odometry),
    # coverage
    assert len(seen) >= least


def test_simulate_builds_its_mission_from_the_flags():
    """No flag: exactly ``MissionConfig()``; the old flags (``--no-selector``, ``--noise``) still work; tuples
    (fixed, optional, any length) parse, and :func:`to_flags` remakes a changed tree."""
    from exploregs.cli import build_parser
    from shared.config import from_args, override, to_flags

    def build(*argv: str) -> MissionConfig:
        return from_args(MissionConfig, build_parser().parse_args(["simulate", "--out", "o", *argv]))

    assert build() == MissionConfig()
    got = build("--world", "w.world", "--max-time", "12", "--seed", "1", "--mode", "sweep", "--frame-period", "0.5",
                "--no-selector", "--noise", "--start", "1.5", "-2", "--planner.view.radii", "1", "2.5",
                "--vehicle.autopilot", "ardupilot", "--camera.cx", "none")
    want = override(MissionConfig(), {"world": "w.world", "max_time": 12.0, "seed": 1, "mode": "sweep",
                                      "frame_period": 0.5, "selector": False, "camera.noise": True,
                                      "start": (1.5, -2.0), "planner.view.radii": (1.0, 2.5),
                                      "vehicle.autopilot": "ardupilot"})
    assert got == want and build("--camera.noise") == build("--noise")
    assert build("--start", "1", "2", "--start", "none").start is None
    assert build(*to_flags(got, MissionConfig())) == got
    assert to_flags(override(got, {"start": None}), got) == ["--start", "none"]
    for bad in (["--start", "1"], ["--start", "1", "none"], ["--mode", "fly"], ["--vehicle.autopilot", "apm"]):
        with pytest.raises(SystemExit):
            build(*bad)
    with pytest.raises(InputError, match="--frame-period"):
        build("--frame-period", "0")


def test_edge_and_server_build_their_settings_from_the_flags(tmp_path):
    """``exploregs edge``: no flag but --out gives ``AgentConfig(out)``; the flags of tests, benchmarks and README
    keep their meaning (``--no-depth``, ``--quiet``, ``--spool-max-mb``, ``--world``/``--max-time``/``--seed``), the
    simulator's settings are simulate's; a simulator setting with ``--replay`` is refused by name. ``exploregs
    server``: the same for StationConfig (``--store-only``, ``--no-in-flight``, ``--server-id``). Both settings trees
    read back from their config.json."""
    from exploregs.cli import build_parser
    from exploregs.edge_cli import agent_config
    from shared.config import from_args, override

    p = build_parser()

    def edge(*argv: str) -> AgentConfig:
        return agent_config(p.parse_args(["edge", "--out", "o", *argv]))

    assert edge() == AgentConfig(out=Path("o"))
    got = edge("--connect", "tcp/127.0.0.1:1", "--fleet", "f", "--drone", "d", "--world", "w.world", "--max-time", "9",
               "--seed", "3", "--camera.noise", "--vehicle.odometry.drift-pos", "0", "--no-depth", "--quiet",
               "--no-wait", "--spool-max-mb", "2", "--spool", "sp", "--timeout", "5", "--jpeg-quality", "70")
    sim = override(MissionConfig(), {"world": "w.world", "max_time": 9.0, "seed": 3, "camera.noise": True,
                                     "vehicle.odometry.drift_pos": 0.0})
    assert got == AgentConfig(out=Path("o"), connect=["tcp/127.0.0.1:1"], fleet="f", drone="d", sim=sim, depth=False,
                              quiet=True, wait=False, spool_max_mb=2.0, spool=Path("sp"), timeout=5.0, jpeg_quality=70)
    assert edge("--replay", "m", "--speed", "0").replay == Path("m") and edge("--drain").drain
    for bad, where in ((["--replay", "m", "--max-time", "5"], "--max-time"), (["--drain", "--camera.width", "9"],
                                                                               "--camera.width"),
                       (["--replay", "m", "--drain"], "--replay"), (["--fleet", "a/b"], "fleet")):
        with pytest.raises(InputError, match=where):
            edge(*bad)
    with pytest.raises(SystemExit):
        p.parse_args(["edge", "--out", "o", "--no-selector"])  # the agent streams the selector's keyframes

    def server(*argv: str) -> StationConfig:
        return from_args(StationConfig, p.parse_args(["server", "--store", "s", *argv]),
                         exclude=STATION_FLAGS_ELSEWHERE)

    base = server()
    assert base == StationConfig(store="s", server_id=base.server_id) and base.server_id
    got = server("--store-only", "--no-in-flight", "--server-id", "gs1", "--workers", "2", "--forget-after", "0")
    assert (got.store_only, got.in_flight, got.server_id, got.workers, got.forget_after) == (True, False, "gs1", 2, 0)
    with pytest.raises(InputError, match="--workers"):
        server("--workers", "0")
    for cfg in (got, AgentConfig(out=tmp_path, sim=sim, replay=Path("r"))):
        write_config(cfg, tmp_path)
        assert read_config(tmp_path, type(cfg)) == cfg
    assert read_config(tmp_path, MissionConfig) == sim  # `simulate --config EDGE_OUT/config.json` flies it again


def test_edge_and_server_rerun_from_their_config_json(tmp_path, monkeypatch):
    """``exploregs edge --config OUT/config.json`` and ``exploregs server --config STORE/config.json`` start from the
    recorded settings (the link's included), the flags given override them; without ``--config`` a required setting
    missing is an error naming its flag. The server's is read as its command would run it (``run_station`` caught)."""
    import flows.station as station
    from exploregs.cli import build_parser
    from exploregs.edge_cli import agent_config
    from flows.station_cli import _server

    p = build_parser()
    first = agent_config(p.parse_args(["edge", "--out", str(tmp_path / "e1"), "--connect", "tcp/127.0.0.1:1",
                                       "--fleet", "f", "--drone", "d", "--seed", "3", "--no-depth", "--timeout", "7"]))
    write_config(first, tmp_path / "e1")
    again = agent_config(p.parse_args(["edge", "--config", str(tmp_path / "e1"), "--out", str(tmp_path / "e2"),
                                       "--timeout", "9"]))
    assert again == replace(first, out=tmp_path / "e2", timeout=9.0)
    assert again.sim.seed == 3 and again.connect == ["tcp/127.0.0.1:1"] and not again.depth
    with pytest.raises(InputError, match="--out required"):
        agent_config(p.parse_args(["edge", "--fleet", "f"]))

    ran: list[StationConfig] = []
    monkeypatch.setattr(station, "run_station", lambda cfg: ran.append(cfg) or 0)
    monkeypatch.setattr(station, "configure_logging", lambda _: None)
    assert _server(p.parse_args(["server", "--connect", "tcp/127.0.0.1:2", "--store", str(tmp_path / "s"),
                                 "--store-only", "--train.iterations", "11", "--server-id", "gs"])) == 0
    write_config(ran[0], tmp_path / "s")
    assert _server(p.parse_args(["server", "--config", str(tmp_path / "s"), "--workers", "2"])) == 0
    assert ran[1] == replace(ran[0], workers=2)
    assert ran[1].run.train.iterations == 11 and ran[1].store_only and ran[1].connect == ["tcp/127.0.0.1:2"]
    with pytest.raises(InputError, match="--store required"):
        _server(p.parse_args(["server", "--connect", "tcp/127.0.0.1:2"]))


def test_the_command_line_loads_no_numpy():
    """Every command's parser (simulate's MissionConfig tree included) is built from standard-library modules."""
    import subprocess
    import sys

    code = "import sys; from exploregs.cli import build_parser; build_parser(); print('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_mission_config_json_round_trip(tmp_path):
    cfg = from_dict(MissionConfig, {"start": [1, 2], "planner": {"view": {"radii": [1.5, 3]}}, "mode": "sweep"})
    assert cfg.start == (1.0, 2.0) and cfg.planner.view.radii == (1.5, 3.0)
    write_config(cfg, tmp_path)
    assert read_config(tmp_path, MissionConfig) == cfg
    assert from_dict(MissionConfig, to_dict(MissionConfig())) == MissionConfig()
    for bad, where in (({"start": [1]}, "start"), ({"mode": "fly"}, "mode"), ({"planner": {"view": {"radii": 2}}},
                                                                              "radii")):
        with pytest.raises(InputError, match=where):
            from_dict(MissionConfig, bad)


def test_config_json_round_trip_and_strict_reading(tmp_path):
    cfg = from_dict(RunConfig, {"dataset": "d", "align": {"solver": {"method": "adam"}}, "train": {
        "background": [1, 1, 1]}})
    assert cfg.align.solver.method == "adam" and cfg.train.background == (1.0, 1.0, 1.0)
    write_config(cfg, tmp_path)
    assert read_config(tmp_path / "config.json", RunConfig) == cfg
    assert read_config(tmp_path, TrainConfig) == cfg.train  # a part of a larger tree
    assert read_config(tmp_path, AlignConfig) == cfg.align
    for bad, where in (({"align": {"solvr": {}}}, "solvr"), ({"train": {"iterations": "many"}}, "iterations"),
                       ({"align": {"poses": "guess"}}, "poses"), ({"align": {"views": None}}, "views")):
        with pytest.raises(InputError, match=where):
            from_dict(RunConfig, bad)
    (tmp_path / "x.json").write_text(json.dumps({"type": "SelectConfig", "config": {}}))
    with pytest.raises(InputError, match="SelectConfig"):
        read_config(tmp_path / "x.json", TrainConfig)
    with pytest.raises(InputError, match="nope"):
        read_config(tmp_path / "nope.json", TrainConfig)


def test_config_file_then_flags(tmp_path):
    from exploregs.cli import build_parser
    from flows.cli import run_config

    base = from_dict(RunConfig, {"dataset": "d1", "align": {"views": "keyframes"}, "train": {"iterations": 7}})
    write_config(base, tmp_path)
    args = build_parser().parse_args(["run", "--out", "o", "--config", str(tmp_path / "config.json"),
                                      "--train.iterations", "9", "--align.max-size", "none",
                                      "--no-align.solver.robust"])
    cfg = run_config(args)
    assert (cfg.dataset, cfg.align.views, cfg.train.iterations, cfg.align.max_size) == ("d1", "keyframes", 9, None)
    assert cfg.align.solver.robust is False and cfg.train.max_size == TrainConfig().max_size
    args = build_parser().parse_args(["run", "d2", "--out", "o"])
    assert run_config(args) == RunConfig(dataset="d2")


def test_one_default_image_size_and_route():
    import inspect

    from server.align.api import align_dataset

    assert TrainConfig().max_size == AlignConfig().max_size == RunConfig().align.max_size
    assert AlignConfig().route == "auto" and "route" not in inspect.signature(align_dataset).parameters


@pytest.fixture(scope="module")
def plane(tmp_path_factory) -> Path:
    return make_plane_dataset(tmp_path_factory.mktemp("plane"), n=9, width=64, height=48)


TINY = ["--engine", "local", "--select.strategy", "swin-2", "--align.backend", "depth", "--align.route", "pointmaps",
        "--align.poses", "given", "--align.max-size", "none", "--train.max-size", "none", "--train.iterations", "30",
        "--train.test-every", "4"]


def test_a_runs_config_json_reruns_to_the_same_outputs(plane, tmp_path):
    first, again = tmp_path / "first", tmp_path / "again"
    assert main(["run", str(plane), "--out", str(first), *TINY]) == 0
    assert main(["run", "--config", str(first / "config.json"), "--out", str(again)]) == 0
    check_contract("run", again)
    doc = json.loads((first / "config.json").read_text())
    assert doc["type"] == "RunConfig" and doc["config"] == to_dict(read_config(again, RunConfig))
    assert doc["config"]["train"]["iterations"] == 30 and doc["config"]["dataset"] == str(plane)
    assert (first / "pairs.json").read_text() == (again / "pairs.json").read_text()
    assert json.loads((first / "summary.json").read_text())["pairs_source"] == "swin-2"  # the strategy asked ran
    a1, a2 = (json.loads((d / "align.json").read_text()) for d in (first, again))
    assert (a1["n_registered"], a1["n_pairs"]) == (a2["n_registered"], a2["n_pairs"])
    assert a1["backend"] == "depth" and a1["backend_settings"]["icp"] == "projective"  # which ICP ran, said
    assert a1["ate"] == pytest.approx(a2["ate"], rel=1e-6, abs=1e-9)
    t1, t2 = (json.loads((d / "train.json").read_text()) for d in (first, again))
    assert t1["test_images"] == t2["test_images"] and t1["iterations"] == t2["iterations"] == 30
    # the CPU trainer's parallel float32 reductions sum in thread order: reruns agree to ~1e-3 dB, not bit for bit
    # (0.0012 dB seen once under load)
    assert t1["psnr"] == pytest.approx(t2["psnr"], abs=1e-2) and t1["gaussians"] == t2["gaussians"]
