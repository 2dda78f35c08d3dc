"""Past one machine: the mission reconstruction as a Prefect deployment that a mission's end triggers.

With a Prefect server (``PREFECT_API_URL``) and ``exploregs server --deployment exploregs-mission/missions``,
the streaming server runs no flow itself: when a mission is complete it emits the Prefect event
``exploregs.mission.finished`` (:func:`emit_mission_finished`), whose payload names the mission folder and the
run options. ``exploregs deploy --pool P`` registers :func:`mission_flow` from this checkout
(``flow.from_source(dir, entrypoint).deploy(work_pool_name=P)``) with a ``DeploymentEventTrigger`` that
turns each such event into a flow run with those parameters; any ``prefect worker start --pool P`` (pool
``--type process``) on a machine that sees the store runs it. The server follows the run through the shared
store (the stages' messages in ``.cache/stages.log``, then ``summary.json``) and sends the results back as usual. Task
results go to ``result_storage`` (a path or an fsspec URL) that several workers can share.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path

from prefect import flow

from server import pipeline
from server.config import RunConfig
from shared.config import from_dict, to_dict

EVENT = "exploregs.mission.finished"
FLOW_NAME = "exploregs-mission"
REPO = Path(__file__).resolve().parents[1]


@flow(name=FLOW_NAME, log_prints=False)
def mission_flow(mission_dir: str, out: str, options: str = "{}") -> dict:
    """Reconstruct one stored mission into ``out`` (the reconstruction flow as a subflow); returns its summary.
    ``options`` is a JSON object of :class:`RunConfig` settings (its config.json form, less ``dataset``) plus
    ``result_storage`` (one string, so an event payload fills it through the trigger's template whatever the types
    inside). The stages' messages go to ``out/.cache/stages.log`` too, so the server that emitted the event can
    follow the run (:func:`wait_for_summary`)."""
    from flows.pipeline import run_flow

    opts = json.loads(options or "{}")
    result_storage = opts.pop("result_storage", None)
    cfg = from_dict(RunConfig, {**opts, "dataset": mission_dir}, "mission_flow options")
    log = stage_log(Path(out))
    log.parent.mkdir(parents=True, exist_ok=True)

    def record(msg: str) -> None:
        with open(log, "a") as f:
            f.write(msg.replace("\n", " ") + "\n")

    token = pipeline.listen(record)
    try:
        return run_flow(cfg, out, result_storage=result_storage)
    finally:
        pipeline.unlisten(token)


def stage_log(run_dir: Path) -> Path:
    """The stage messages of a run started by :func:`mission_flow`, one a line."""
    return pipeline.cache_dir(Path(run_dir)) / "stages.log"


def event_payload(run: RunConfig, run_dir: Path, result_storage: str | None) -> dict:
    """The event's payload: :func:`mission_flow`'s parameters."""
    opts = to_dict(run)
    opts.pop("dataset")
    opts["result_storage"] = result_storage
    return {"mission_dir": run.dataset, "out": str(run_dir), "options": json.dumps(opts)}


def emit_mission_finished(station_cfg, m, run: RunConfig, run_dir: Path) -> None:  # noqa: ANN001 - StationConfig, Mission
    """Emit ``exploregs.mission.finished`` for mission ``m`` (the deployment's trigger starts the run)."""
    from prefect.events import emit_event

    Path(run_dir).mkdir(parents=True, exist_ok=True)
    for stale in (Path(run_dir) / "summary.json", stage_log(run_dir)):
        stale.unlink(missing_ok=True)
    ev = emit_event(event=EVENT, resource={"prefect.resource.id": f"exploregs.mission.{m.fleet}.{m.drone}."
                                                                  f"{m.mission}",
                                           "exploregs.deployment": station_cfg.deployment or ""},
                    payload=event_payload(run, run_dir, station_cfg.result_storage))
    logging.getLogger("exploregs.server").info("%s: emitted %s (event %s) for deployment %s", m.name, EVENT,
                                               getattr(ev, "id", None), station_cfg.deployment)


def wait_for_summary(run_dir: Path, on_stage: Callable[[str], None], stop: threading.Event,
                     timeout: float = 3600.0) -> dict | None:
    """Follow a run on another machine through the shared store until its ``summary.json`` appears."""
    deadline = time.time() + timeout
    log = stage_log(run_dir)
    seen = 0
    on_stage("select: waiting for a worker to pick the run up")
    while not stop.is_set() and time.time() < deadline:
        if log.is_file():
            lines = log.read_text().splitlines()
            if len(lines) > seen:
                seen = len(lines)
                on_stage(f"{lines[-1]} (on a worker)")
        s = Path(run_dir) / "summary.json"
        if s.is_file():
            try:
                return json.loads(s.read_text())
            except ValueError:
                pass  # being written
        time.sleep(0.5)
    return None


def deploy(pool: str, name: str = "missions", source: str | Path = REPO) -> str:
    """Register :func:`mission_flow` from ``source`` on work pool ``pool`` (created as ``--type process`` when
    missing) with a trigger on :data:`EVENT`; returns ``flow/deployment``. The result storage travels in each
    event (``exploregs server --result-storage``)."""
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.actions import WorkPoolCreate
    from prefect.events import DeploymentEventTrigger

    with get_client(sync_client=True) as client:
        try:
            client.read_work_pool(pool)
        except Exception:  # noqa: BLE001 - ObjectNotFound: create it
            client.create_work_pool(WorkPoolCreate(name=pool, type="process"))
    params = {k: "{{ event.payload." + k + " }}" for k in ("mission_dir", "out", "options")}
    trigger = DeploymentEventTrigger(name="mission finished", expect={EVENT},
                                     match={"prefect.resource.id": "exploregs.mission.*"}, parameters=params)
    src = mission_flow.from_source(source=str(Path(source).resolve()), entrypoint="flows/fleet.py:mission_flow")
    src.deploy(name=name, work_pool_name=pool, triggers=[trigger], print_next_steps=False)
    return f"{FLOW_NAME}/{name}"
