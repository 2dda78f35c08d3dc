"""The viewer's web server (FastAPI on uvicorn): the page, the vendored viewer library, and the run's data."""

from __future__ import annotations

import errno
import socket
import sys
from pathlib import Path

from shared.errors import InputError

STATIC = Path(__file__).resolve().parent / "static"


def offline_app(view):  # noqa: ANN001, ANN201 - a RunView in, a FastAPI app out (fastapi imported lazily)
    """The app that serves one run folder: ``/`` the page, ``/api/run`` its description, ``/api/splat.splat``."""
    from fastapi import FastAPI, HTTPException
    from fastapi.responses import FileResponse, Response
    from fastapi.staticfiles import StaticFiles

    app = FastAPI(title="ExploreGS viewer", docs_url=None, redoc_url=None, openapi_url=None)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/")
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    @app.get("/favicon.ico")
    def favicon() -> Response:
        return Response(status_code=204)

    @app.get("/api/run")
    def run() -> dict:
        return view.describe()

    @app.get("/api/splat.splat")
    def splat() -> Response:
        return Response(view.splat, media_type="application/octet-stream")

    @app.get("/api/map.png")
    def map_png() -> FileResponse:
        if view.map_png is None:
            raise HTTPException(404, "this run's mission has no map.png")
        return FileResponse(view.map_png)

    return app


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on ``host:port`` (port 0: any free one); a port in use raises InputError."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as e:
        sock.close()
        if e.errno == errno.EADDRINUSE:
            raise InputError(f"port {port} on {host} is in use (pick another with --port)") from None
        raise InputError(f"cannot listen on {host}:{port}: {e.strerror}") from None
    sock.listen(128)
    return sock


def serve(app, sock: socket.socket, what: str) -> None:  # noqa: ANN001 - a FastAPI app
    """Run ``app`` on the bound socket until Ctrl-C, after printing the address."""
    import uvicorn

    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    print(f"viewer: http://{shown}:{port}/ ({what}; Ctrl-C to stop)", file=sys.stderr, flush=True)
    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on")
    uvicorn.Server(config).run(sockets=[sock])
