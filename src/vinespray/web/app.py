"""The editor's HTTP side: the page, its static files and the JSON API under ``/api/``.

Every ``/api/`` call and the page itself need the session's token, as the ``token`` query
parameter or an ``Authorization: Bearer`` header (401 otherwise). Errors are JSON
``{"error": "<one line>"}``: 400 bad request (malformed JSON too), 401 token, 403 a path outside
the folder, 404 unknown, 422 an invalid row (with ``"at"``, the offending point), 500 a bug.
See ``docs/editor.md``.
"""

from __future__ import annotations

import contextlib
import hmac
import json
import logging
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path
from typing import Any
from urllib.parse import quote

from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Receive, Scope, Send

from vinespray.errors import VinesprayError, squash
from vinespray.io_util import check_replaceable
from vinespray.web.background import IMAGE_TYPES, Background
from vinespray.web.jobs import Jobs
from vinespray.web.paths import PathRefused, resolve_inside, row_files
from vinespray.web.session import EditorSession, InvalidRow, NotFound

log = logging.getLogger(__name__)

STATIC = Path(__file__).with_name("static")
#: the page loads nothing from anywhere else (no CDN, no network)
CSP = (
    "default-src 'self'; img-src 'self' data: blob:; style-src 'self'; script-src 'self'; "
    "connect-src 'self'; frame-ancestors 'none'; form-action 'none'"
)
#: the largest request body read (a row of 100 000 points is about 6 MB of JSON)
MAX_BODY_BYTES = 16_000_000


class BadRequest(VinesprayError):
    """A request the API cannot use (HTTP 400)."""


def error_response(status: int, message: str, **extra: Any) -> JSONResponse:
    return JSONResponse({"error": squash(message), **extra}, status_code=status)


def _token_of(request: Request) -> str | None:
    header = request.headers.get("authorization", "")
    if header[:7].lower() == "bearer ":
        return header[7:].strip()
    return request.query_params.get("token")


class TokenGate:
    """ASGI middleware: the page and every ``/api/`` path need the token (401 otherwise)."""

    def __init__(self, app: ASGIApp, *, token: str) -> None:
        self.app = app
        self.token = token.encode()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if scope["type"] == "http" and (path == "/" or path.startswith("/api")):
            given = _token_of(Request(scope))
            if given is None or not hmac.compare_digest(given.encode(), self.token):
                what = "missing" if given is None else "wrong"
                message = (
                    f"access token {what}: open the URL vinespray edit printed, or send "
                    "'Authorization: Bearer <token>'"
                )
                response: Response = error_response(401, message)
                if path == "/":
                    response = HTMLResponse(f"<p>{message}</p>", status_code=401)
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)


Endpoint = Callable[[Request], Awaitable[Response]]


def _api(handler: Callable[[Request], Awaitable[Any]]) -> Endpoint:
    """An API endpoint: its answer as JSON, its errors as ``{"error": ...}`` with a status."""

    async def endpoint(request: Request) -> Response:
        try:
            result = await handler(request)
        except PathRefused as exc:
            return error_response(403, str(exc))
        except InvalidRow as exc:
            return error_response(422, str(exc), at=exc.at)
        except NotFound as exc:
            return error_response(404, str(exc))
        except VinesprayError as exc:
            return error_response(400, str(exc))
        except Exception as exc:  # a bug: one line for the page, the traceback in the log
            log.exception("internal error in %s", request.url.path)
            return error_response(500, f"internal error: {type(exc).__name__}: {exc}")
        if isinstance(result, Response):
            return result
        return JSONResponse(result, headers={"Cache-Control": "no-store"})

    return endpoint


def _reject_constant(name: str) -> None:
    raise ValueError(f"{name} is not JSON")


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object's pairs as a dict; a key given twice is refused (as the YAML reader
    refuses it), not silently the last one."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"key {key!r} given twice")
        out[key] = value
    return out


async def _json(request: Request, *, required: bool = True) -> Any:
    """The request's JSON body; raises :class:`BadRequest` for malformed JSON."""
    chunks: list[bytes] = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY_BYTES:
            raise BadRequest(f"request body larger than {MAX_BODY_BYTES} bytes")
        chunks.append(chunk)
    raw = b"".join(chunks)
    if not raw.strip():
        if required:
            raise BadRequest("expected a JSON body")
        return None
    try:
        return json.loads(
            raw.decode("utf-8"), parse_constant=_reject_constant, object_pairs_hook=_unique_keys
        )
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise BadRequest(f"malformed JSON: {exc}") from None


def _mapping(body: Any, keys: tuple[str, ...]) -> dict[str, Any]:
    if body is None:
        return {}
    if not isinstance(body, dict):
        raise BadRequest(f"expected a JSON object with {', '.join(keys)}")
    unknown = [k for k in body if k not in keys]
    if unknown:
        raise BadRequest(f"{unknown[0]}: unknown key (known keys: {', '.join(keys)})")
    return body


def create_app(
    session: EditorSession,
    *,
    token: str,
    runs_dir: Path,
    background: Background | None = None,
    jobs: Jobs | None = None,
) -> Starlette:
    """The editor application for ``session``; simulations write under ``runs_dir`` unless the
    request names a folder inside the working directory."""
    back = background if background is not None else Background()
    runner = jobs if jobs is not None else Jobs()
    quoted = quote(token)

    def figure_url(job_id: str, name: str) -> str:
        return f"/api/simulate/{job_id}/figures/{quote(name)}?token={quoted}"

    async def index(request: Request) -> Response:
        html = (STATIC / "index.html").read_text(encoding="utf-8")
        return HTMLResponse(
            html, headers={"Content-Security-Policy": CSP, "Cache-Control": "no-store"}
        )

    async def get_row(request: Request) -> Any:
        return session.row_mapping()

    async def put_row(request: Request) -> Any:
        return session.put(await _json(request))

    async def get_status(request: Request) -> Any:
        return {**session.status(), "folder": session.root.name}

    async def get_files(request: Request) -> Any:
        return {"files": row_files(session.root)}

    async def post_open(request: Request) -> Any:
        body = _mapping(await _json(request), ("path",))
        if "path" not in body:
            raise BadRequest("path: missing (the row file to open, relative to the folder)")
        return session.open(body["path"])

    async def post_save(request: Request) -> Any:
        body = _mapping(await _json(request, required=False), ("path",))
        return session.save(body.get("path"))

    async def get_reference(request: Request) -> Any:
        return session.reference()

    async def get_background(request: Request) -> Any:
        url = f"/api/background/image?token={quoted}" if back.kind == "image" else None
        return back.view(url)

    async def get_background_image(request: Request) -> Any:
        if back.image is None:
            raise NotFound("no photo was given (vinespray edit --image PHOTO)")
        media = IMAGE_TYPES[back.image.suffix.lower()]
        return FileResponse(back.image, media_type=media)

    async def post_simulate(request: Request) -> Any:
        body = _mapping(await _json(request, required=False), ("out",))
        out = None
        if body.get("out") is not None:
            out = resolve_inside(session.root, body["out"])
            check_replaceable(out, kind="run")
        row = session.valid_row()
        job = runner.start(row, session.config, out_dir=out, runs_dir=runs_dir)
        return {"id": job.id}

    def _job(request: Request) -> Any:
        job = runner.get(request.path_params["job_id"])
        if job is None:
            raise NotFound(f"simulation {request.path_params['job_id']}: no such simulation")
        return job

    async def get_simulate(request: Request) -> Any:
        job = _job(request)
        return {**job.view(), "figures": [figure_url(job.id, name) for name in job.figures]}

    async def get_figure(request: Request) -> Any:
        job = _job(request)
        name = request.path_params["name"]
        if name not in job.figures:
            raise NotFound(f"simulation {job.id}: no figure {name!r}")
        return FileResponse(job.out_dir / name, media_type="image/png")

    async def not_found(request: Request, exc: Exception) -> Response:
        status = exc.status_code if isinstance(exc, HTTPException) else 404
        detail = exc.detail if isinstance(exc, HTTPException) else "not found"
        if request.url.path.startswith("/api"):
            return error_response(status, f"{request.method} {request.url.path}: {detail}")
        return Response(str(detail), status_code=status, media_type="text/plain")

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        yield
        runner.shutdown()

    routes = [
        Route("/", index),
        Route("/api/row", _api(get_row), methods=["GET"]),
        Route("/api/row", _api(put_row), methods=["PUT"]),
        Route("/api/status", _api(get_status), methods=["GET"]),
        Route("/api/files", _api(get_files), methods=["GET"]),
        Route("/api/open", _api(post_open), methods=["POST"]),
        Route("/api/save", _api(post_save), methods=["POST"]),
        Route("/api/reference", _api(get_reference), methods=["GET"]),
        Route("/api/background", _api(get_background), methods=["GET"]),
        Route("/api/background/image", _api(get_background_image), methods=["GET"]),
        Route("/api/simulate", _api(post_simulate), methods=["POST"]),
        Route("/api/simulate/{job_id}", _api(get_simulate), methods=["GET"]),
        Route("/api/simulate/{job_id}/figures/{name}", _api(get_figure), methods=["GET"]),
        Mount("/static", app=StaticFiles(directory=STATIC), name="static"),
    ]
    app = Starlette(
        routes=routes,
        middleware=[Middleware(TokenGate, token=token)],
        exception_handlers={404: not_found, 405: not_found},
        lifespan=lifespan,
    )
    app.state.session = session
    app.state.jobs = runner
    return app
