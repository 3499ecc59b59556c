"""``vinespray edit [ROW] [--image PHOTO | --scan SCAN] [--port N] [--no-browser]``."""

from __future__ import annotations

import argparse
import logging
import os
import secrets
import signal
import socket
import sys
import tempfile
import threading
import webbrowser
from pathlib import Path
from typing import Any

from vinespray.errors import VinesprayError

log = logging.getLogger(__name__)


def register(sub: Any) -> None:
    """Add the ``edit`` sub-command to the CLI's sub-parsers."""
    p = sub.add_parser(
        "edit",
        help="edit a row in the browser: boundaries over a photo or a scan, live validation, "
        "reference, simulation",
    )
    p.add_argument(
        "row", nargs="?", help="row file to edit (.yaml or .csv), inside the current folder"
    )
    back = p.add_mutually_exclusive_group()
    back.add_argument("--image", metavar="PHOTO", help="photo of the row side as background")
    back.add_argument("--scan", metavar="SCAN", help="point cloud of the row as background")
    p.add_argument("--config", help="run configuration (YAML); default: built-in defaults")
    p.add_argument("--port", type=int, default=0, help="port on 127.0.0.1 (default: any free port)")
    p.add_argument("--no-browser", action="store_true", help="print the URL, do not open it")
    p.set_defaults(func=cmd_edit)


def _listen(port: int) -> socket.socket:
    if not 0 <= port <= 65535:
        raise VinesprayError(f"--port {port}: expected 0..65535 (0: any free port)")
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(("127.0.0.1", port))
    except OSError as exc:
        sock.close()
        raise VinesprayError(f"--port {port}: cannot listen on 127.0.0.1: {exc.strerror}") from None
    sock.listen(64)
    return sock


def _has_browser() -> bool:
    """Whether to open a browser: on a desktop, or when ``BROWSER`` names one (without a
    display Python would start a text-mode browser in this terminal)."""
    if os.environ.get("BROWSER") or sys.platform in ("darwin", "win32"):
        return True
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return True
    log.warning("no display: open the URL above in a browser")
    return False


def cmd_edit(args: argparse.Namespace) -> int:
    try:
        import starlette  # noqa: F401
        import uvicorn
    except ImportError as exc:
        raise VinesprayError(
            f"vinespray edit needs {exc.name}: pip install 'vinespray[web]'"
        ) from None

    from vinespray.config import load_config, say_warnings
    from vinespray.io_util import path_kind
    from vinespray.web import background as bg
    from vinespray.web.app import create_app
    from vinespray.web.paths import ROW_SUFFIXES, resolve_inside
    from vinespray.web.session import EditorSession

    root = Path.cwd().resolve()
    config = load_config(args.config) if args.config else None
    back = bg.Background()
    if args.image:
        back = bg.photo(args.image)
    elif args.scan:
        back = bg.scan(args.scan)
    row, path = None, None
    if args.row:
        given = Path(args.row)
        relative = os.path.relpath(given.resolve(), root) if given.is_absolute() else args.row
        if relative.split(os.sep)[0] == "..":
            raise VinesprayError(
                f"{args.row}: outside the folder the editor works in ({root}); start "
                "vinespray edit in a folder that holds the row (it saves only inside it)"
            )
        path = resolve_inside(root, relative)  # files are saved inside the folder only
        # (path_kind: a name the file system refuses is one line, not pathlib's OSError)
        kind = path_kind(path, what="row file", error=VinesprayError)
        if kind == "folder":
            raise VinesprayError(f"{args.row}: is a folder, not a row file")
        if path.suffix.lower() not in ROW_SUFFIXES:  # (it could never be saved)
            raise VinesprayError(
                f"{args.row}: unknown row file type {path.suffix!r} (expected "
                f"{', '.join(ROW_SUFFIXES)})"
            )
        if kind == "missing":
            log.info("%s: no such file yet, starting with an empty row", args.row)
    elif back.detected is not None:
        row = back.detected
    session = EditorSession(root, config=config, row=row, path=path)
    say_warnings(session.config)  # once: the page's runs derive it again, silently
    if path is not None and path.exists():
        opened = session.open(relative)  # (a row with invalid points opens, to be fixed)
        if not opened["valid"]:
            log.warning("%s", opened["error"])
    token = secrets.token_urlsafe(24)
    sock = _listen(args.port)
    host, port = sock.getsockname()[:2]
    url = f"http://{host}:{port}/?token={token}"
    with tempfile.TemporaryDirectory(prefix="vinespray-edit-") as runs:
        app = create_app(session, token=token, runs_dir=Path(runs), background=back)
        server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
        sys.stdout.write(url + "\n")
        sys.stdout.flush()
        if not args.no_browser and _has_browser():
            threading.Timer(0.3, webbrowser.open, args=(url,)).start()
        log.info("editing %s in %s", args.row or "a new row", root)
        # uvicorn shuts down on Ctrl+C or SIGTERM, then raises the signal again: here that ends
        # the editor normally, so the runs' temporary folder is removed
        previous = {sig: signal.signal(sig, _stop) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            server.run(sockets=[sock])
        except _Stopped:
            pass
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    return 0


class _Stopped(Exception):
    """Ctrl+C or SIGTERM after uvicorn has shut down."""


def _stop(signum: int, frame: object) -> None:
    raise _Stopped
