"""The service's HTTP and WebSocket API (FastAPI: its OpenAPI document is served at ``/openapi.json``,
an interactive page at ``/docs``) and the live view page at ``/``.

Errors are JSON ``{"detail": "<one sentence>"}`` with a 4xx status: 400 a request the service
cannot act on (bad option), 401 no or wrong token (nothing was done), 404 no such run or file,
409 a run is flying already / none to abort, 422 a bad mission (``{"detail": {"ok": false,
"errors": [...]}}``, the lines ``swarm-gcs check`` prints) or a malformed body.

Follow a run: ``GET /api/runs/{id}/live`` (the newest frame) or the WebSocket
``/api/runs/{id}/ws`` (the scene, then every frame, :mod:`gcs.service.live`; the last frame has
``phase: "done"``, then the socket closes). A follower slower than the feed gets the newest frame,
never a backlog.
"""

from __future__ import annotations

import asyncio
import contextlib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

from fastapi import Body, Depends, FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field

from gcs.agents.runner import AgentsMode
from gcs.service.auth import Access
from gcs.service.missions import check_mission, list_missions, stage
from gcs.service.replay import replay_document
from gcs.service.runs import RunBusyError, RunManager, RunOptions
from protocols.errors import UserError

STATIC = resources.files("gcs.service") / "static"


class MissionSource(BaseModel):
    """A mission: by ``name`` (a file of the service's missions folder, ``GET /api/missions``) or as the
    ``yaml`` text of a mission file (``file_name`` is how error messages name it)."""

    model_config = ConfigDict(extra="forbid")
    name: str | None = Field(None, examples=["paper-s1-diamond.yaml"])
    yaml: str | None = Field(None, description="the text of a mission file (YAML or JSON)")
    file_name: str = "mission.yaml"


class StartRequest(MissionSource):
    """A run to start: the mission, and the ``swarm-gcs run`` options."""

    agents: str = Field("threads", description="threads | processes | groups[:K] | external")
    mavlink_out: list[str] = Field(
        default_factory=list, description="pymavlink outputs to forward the telemetry to", examples=[[]]
    )
    mavlink_commands: bool = Field(False, description="pass what the forwarded tools send a vehicle on to it")


def create_app(manager: RunManager, access: Access, missions_dir: Path | None) -> FastAPI:
    """The application (module docstring)."""
    app = FastAPI(
        title="swarm-gcs",
        version="1",
        description="Ground control for quadrotor swarms: validate missions, fly one run at a time, "
        "follow it live, abort it, read past runs' results. Control needs the token "
        "(`Authorization: Bearer <token>`); reading is open on this machine.",
    )
    staging = manager.runs_dir / ".incoming"
    read = [Depends(access.read)]
    control = [Depends(access.control)]

    def staged(source: MissionSource) -> Any:
        try:
            return stage(
                missions_dir, staging, name=source.name, text=source.yaml, file_name=source.file_name
            )
        except UserError as error:
            raise HTTPException(400, str(error)) from None

    def run_dir(run_id: str) -> Path:
        try:
            return manager.run_dir(run_id)
        except KeyError:
            raise HTTPException(404, f"no run {run_id!r} (GET /api/runs lists them).") from None

    @app.get("/", response_class=HTMLResponse, include_in_schema=False)
    def page(request: Request) -> HTMLResponse:
        if not access.may_read(request):
            raise HTTPException(401, "open the page with ?token=<token> from another machine.")
        return HTMLResponse((STATIC / "index.html").read_text())

    @app.get("/api/health", dependencies=read)
    def health() -> dict:
        """The service is up; which run it flies, if any."""
        active = manager.active()
        return {"ok": True, "flying": active.run_id if active is not None and active.flying else None}

    @app.get("/api/missions", dependencies=read)
    def missions() -> dict:
        """The mission files of the service's missions folder (start one by name)."""
        return {
            "folder": None if missions_dir is None else str(missions_dir),
            "missions": list_missions(missions_dir),
        }

    @app.post(
        "/api/missions/check", dependencies=read, responses={422: {"description": "the mission's problems"}}
    )
    def check(source: MissionSource) -> JSONResponse:
        """Validate a mission and plan its obstacles, as ``swarm-gcs check`` does: 200 with its summary
        and plan, or 422 with every problem (file:line: field: what is wrong)."""
        mission = staged(source)
        verdict = check_mission(mission)
        mission.discard()
        return JSONResponse(verdict, status_code=200 if verdict["ok"] else 422)

    @app.get("/api/runs", dependencies=read)
    def runs() -> dict:
        """Every run in the service's runs folder, newest first, and the one flying."""
        active = manager.active()
        return {
            "flying": active.run_id if active is not None and active.flying else None,
            "runs": manager.list_runs(),
        }

    @app.post(
        "/api/runs",
        dependencies=control,
        status_code=201,
        responses={401: {}, 409: {"description": "a run is flying"}, 422: {"description": "a bad mission"}},
    )
    def start(request: Annotated[StartRequest, Body()]) -> dict:
        """Start a run (built-in SITL, or the mission's vehicles); one at a time."""
        try:
            AgentsMode.parse(request.agents)
        except UserError as error:
            raise HTTPException(400, str(error).replace("--agents", "agents")) from None
        mission = staged(request)
        verdict = check_mission(mission)
        if not verdict["ok"]:
            mission.discard()
            raise HTTPException(422, verdict)
        options = RunOptions(request.agents, tuple(request.mavlink_out), request.mavlink_commands)
        try:
            run = manager.start(mission, options)
        except RunBusyError as error:
            mission.discard()
            raise HTTPException(409, str(error)) from None
        except UserError as error:
            mission.discard()
            raise HTTPException(400, str(error)) from None
        return {
            "id": run.run_id,
            "status": run.status,
            "live": f"/api/runs/{run.run_id}/ws",
            "page": f"/?run={run.run_id}",
        }

    @app.get("/api/runs/{run_id}", dependencies=read)
    def describe(run_id: str) -> dict:
        """A run's status, verdict (``ok``, ``reasons``), ``metrics.json`` and files."""
        try:
            return manager.describe(run_id)
        except KeyError:
            raise HTTPException(404, f"no run {run_id!r} (GET /api/runs lists them).") from None

    @app.post("/api/runs/{run_id}/abort", dependencies=control, status_code=202)
    def abort(run_id: str) -> dict:
        """Land the swarm of a flying run now (the run then ends as ``aborted``)."""
        try:
            run = manager.abort(run_id)
        except KeyError:
            raise HTTPException(404, f"no run {run_id!r} flown by this service.") from None
        except RunBusyError as error:
            raise HTTPException(409, str(error)) from None
        return {"id": run_id, "status": run.status}

    @app.get("/api/runs/{run_id}/live", dependencies=read)
    def live(run_id: str) -> dict:
        """The newest live frame of a run this service flies or flew (:mod:`gcs.service.live`)."""
        run = manager.live(run_id)
        frame = run.feed.latest() if run is not None else None
        if frame is None:
            raise HTTPException(404, f"run {run_id!r} has no live feed here (replay it instead).")
        return frame

    @app.get("/api/runs/{run_id}/scene", dependencies=read)
    def scene(run_id: str) -> dict:
        """What the view draws that does not move: obstacles, margin, planned path, vehicles."""
        run = manager.live(run_id)
        if run is None:
            raise HTTPException(404, f"run {run_id!r} has no live feed here (replay it instead).")
        return run.feed.scene

    @app.get("/api/runs/{run_id}/replay", dependencies=read)
    def replay(run_id: str, rate_hz: float = 10.0) -> dict:
        """A finished run from its tlogs, for the view to play (:mod:`gcs.service.replay`)."""
        run = manager.live(run_id)
        if run is not None and run.flying:
            raise HTTPException(409, f"run {run_id!r} is still flying: follow it live.")
        if not 0.5 <= rate_hz <= 50:
            raise HTTPException(400, "rate_hz must be between 0.5 and 50.")
        try:
            return replay_document(run_dir(run_id), rate_hz)
        except UserError as error:
            raise HTTPException(422, str(error)) from None

    @app.get("/api/runs/{run_id}/files/{name}", dependencies=read)
    def file(run_id: str, name: str) -> FileResponse:
        """One file of a run directory (``metrics.json``, a figure, a tlog...)."""
        path = run_dir(run_id) / name
        if "/" in name or name.startswith(".") or not path.is_file():
            raise HTTPException(404, f"run {run_id!r} has no file {name!r}.")
        return FileResponse(path)

    @app.websocket("/api/runs/{run_id}/ws")
    async def follow(websocket: WebSocket, run_id: str) -> None:
        """The scene, then every live frame; closes after the last (``phase: "done"``)."""
        if not access.may_read(websocket):
            await websocket.close(code=4401, reason="the token is needed from another machine")
            return
        run = manager.live(run_id)
        if run is None:
            await websocket.close(code=4404, reason=f"no live run {run_id}")
            return
        await websocket.accept()
        await websocket.send_json({"type": "scene", "run": run_id, "scene": run.feed.scene})
        loop = asyncio.get_running_loop()
        newest: asyncio.Queue[tuple[str, bool]] = asyncio.Queue(maxsize=1)

        def keep_newest(item: tuple[str, bool]) -> None:
            if newest.full():
                newest.get_nowait()
            newest.put_nowait(item)

        def on_frame(text: str, final: bool) -> None:
            with contextlib.suppress(RuntimeError):  # the loop is closing: the service stops
                loop.call_soon_threadsafe(keep_newest, (text, final))

        unfollow = run.feed.follow(on_frame)
        try:
            while True:
                text, final = await newest.get()
                await websocket.send_text(text)
                if final:
                    break
            await websocket.close()
        except WebSocketDisconnect:
            pass
        finally:
            unfollow()

    app.mount("/static", StaticFiles(directory=str(STATIC)), name="static")
    return app
