"""The viewer's HTTP server: the page (``static/``), the log's records as JSON, and step commands.

Endpoints: ``GET /`` the page; ``GET /static/NAME`` its files (the listed ones only); ``GET
/api/info`` the mode and the result codes' descriptions; ``GET /api/records?since=N`` the records
from the N-th on (header, scene, ticks) with the run's status (finished, paused, breakpoints);
``POST /api/command`` ``{"command": "tick 3"}`` (stepping sessions only: the step commands).
A stdlib ``ThreadingHTTPServer`` on 127.0.0.1 by default; nothing is fetched from elsewhere.
"""

from __future__ import annotations

import json
import queue
import sys
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any
from urllib.parse import parse_qs, urlparse

from bt_manip import msgs
from bt_manip.errors import BtManipError
from bt_manip.export.result_codes import ENUMS

if TYPE_CHECKING:
    from bt_manip.executive import Executive

STATIC = Path(__file__).resolve().parent / "static"
TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
         ".css": "text/css; charset=utf-8", ".txt": "text/plain; charset=utf-8"}
STEP_COMMANDS = ("tick", "t", "continue", "c", "break", "b", "clear")


class ViewerError(BtManipError):
    """The viewer cannot start (port taken, bad address) or was given a bad command."""


class Source:
    """What a page shows: a list of log records (growing during a live run) and a status."""

    mode = "replay"

    def __init__(self, records: list[dict[str, Any]]) -> None:
        self.records = records

    def status(self) -> dict[str, Any]:
        return {"finished": True, "paused": None, "breakpoints": []}

    def command(self, text: str) -> None:
        raise ViewerError("this viewer replays a log: step commands need bt-manip step --view")


def log_records(path: str | Path) -> list[dict[str, Any]]:
    """Every record of a tick log, header first (:func:`bt_manip.executive.read_log` checks it)."""
    from bt_manip.executive import read_log

    log = read_log(path)
    return [log.header, *log.extras, *log.ticks]


class LiveSource(Source):
    """A running executive's records (``keep_log=True``); in ``step`` mode the page's commands go
    to :attr:`commands` for the stepping session to run."""

    def __init__(self, executive: Executive, stepping: bool = False) -> None:
        super().__init__(executive.records)
        self.ex = executive
        self.mode = "step" if stepping else "live"
        self.commands: queue.Queue[str | None] = queue.Queue()

    def status(self) -> dict[str, Any]:
        ex = self.ex
        paused = ex.paused.describe() if ex.paused is not None else None
        return {"finished": ex.finished, "paused": paused, "tick": ex.tick_count,
                "breakpoints": [ex.nodes[i].path for i in sorted(ex.breakpoints)]}

    def command(self, text: str) -> None:
        words = text.split()
        if self.mode != "step":
            raise ViewerError("step commands work in bt-manip step --view only")
        if not words or words[0] not in STEP_COMMANDS:
            raise ViewerError(f"unknown command {text!r}; the page may send: {', '.join(STEP_COMMANDS)}")
        self.commands.put(text)


class PageInput:
    """The stepping session's input: lines from the terminal and commands from the page, in arrival
    order (a file-like ``readline``). End of the terminal's input ends it."""

    def __init__(self, terminal: IO[str], source: LiveSource, echo: IO[str] | None = None) -> None:
        self.terminal = terminal
        self.queue = source.commands
        self.echo = echo
        self._from_page: set[int] = set()
        threading.Thread(target=self._read, daemon=True, name="viewer-stdin").start()

    def _read(self) -> None:
        for line in iter(self.terminal.readline, ""):
            self.queue.put(line)
        self.queue.put(None)

    def isatty(self) -> bool:
        return bool(self.terminal.isatty())

    def readline(self) -> str:
        item = self.queue.get()
        if item is None:
            return ""
        if not item.endswith("\n"):  # from the page
            if self.echo is not None and self.isatty():
                self.echo.write(f"{item}    (from the viewer)\n")
            return item + "\n"
        return item


def code_descriptions() -> dict[str, str]:
    """``{ENUM.CODE: when it happens}`` for the page's candidate reasons."""
    return {f"{cls.__name__}.{m.name}": msgs.code_doc(m).when for cls in ENUMS for m in cls}


def _handler(source: Source) -> type[BaseHTTPRequestHandler]:
    files = {p.name: p for p in STATIC.iterdir() if p.suffix in TYPES}

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - quiet
            pass

        def _send(self, code: int, body: bytes, kind: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, code: int, data: Any) -> None:
            self._send(code, json.dumps(data, default=str).encode("utf-8"), "application/json")

        def do_GET(self) -> None:  # noqa: N802 - http.server's name
            url = urlparse(self.path)
            if url.path == "/favicon.ico":
                self._send(204, b"", "image/x-icon")
            elif url.path in ("/", "/index.html"):
                self._file("index.html")
            elif url.path.startswith("/static/"):
                self._file(url.path[len("/static/"):])
            elif url.path == "/api/info":
                self._json(200, {"mode": source.mode, "codes": code_descriptions()})
            elif url.path == "/api/records":
                try:
                    since = max(0, int(parse_qs(url.query).get("since", ["0"])[0]))
                except ValueError:
                    self._json(400, {"error": "since must be an integer"})
                    return
                n = len(source.records)
                self._json(200, {"records": source.records[since:n], "next": n, "status": source.status()})
            else:
                self._json(404, {"error": f"no such page: {url.path}"})

        def do_POST(self) -> None:  # noqa: N802
            if urlparse(self.path).path != "/api/command":
                self._json(404, {"error": "no such endpoint"})
                return
            try:
                length = int(self.headers.get("Content-Length", "0"))
                text = str(json.loads(self.rfile.read(min(length, 10000)) or b"{}").get("command", "")).strip()
                source.command(text)
            except (ValueError, AttributeError):
                self._json(400, {"error": 'expected JSON {"command": "..."}'})
            except ViewerError as exc:
                self._json(409, {"error": str(exc)})
            else:
                self._json(200, {"ok": True, "command": text})

        def _file(self, name: str) -> None:
            path = files.get(name)
            if path is None:
                self._json(404, {"error": f"no such file: {name}"})
            else:
                self._send(200, path.read_bytes(), TYPES[path.suffix])

    return Handler


class Viewer:
    """The page's server, in a background thread: ``with Viewer(source) as v: print(v.url)``.

    Raises:
        ViewerError: the address cannot be bound (port in use, unknown host).
    """

    def __init__(self, source: Source, host: str = "127.0.0.1", port: int = 8080) -> None:
        self.source = source
        try:
            self.httpd = ThreadingHTTPServer((host, port), _handler(source))
        except OSError as exc:
            raise ViewerError(f"cannot serve the viewer on {host}:{port}: {exc.strerror or exc} "
                              f"(choose another --port)") from None
        self.httpd.daemon_threads = True
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True, name="viewer")
        self._thread.start()

    @property
    def url(self) -> str:
        host, port = self.httpd.server_address[:2]
        name = host.decode() if isinstance(host, bytes) else str(host)
        return f"http://{name}:{port}/"

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def parse_address(text: str, default_port: int = 8080) -> tuple[str, int]:
    """``HOST:PORT``, ``HOST`` or ``:PORT`` (default host 127.0.0.1).

    Raises:
        ViewerError: the port is not a number in 0..65535.
    """
    host, _, port = text.rpartition(":") if ":" in text else (text, "", "")
    try:
        p = int(port) if port else default_port
    except ValueError:
        raise ViewerError(f"bad viewer address {text!r}: expected HOST:PORT") from None
    if not 0 <= p <= 65535:
        raise ViewerError(f"bad viewer port {p}: expected 0..65535")
    return host or "127.0.0.1", p


def wait_for_interrupt(viewer: Viewer, say: Callable[[str], None] = print, stream: IO[str] = sys.stdin) -> None:
    """Keep serving until Ctrl-C (or the end of ``stream`` when it is not a terminal)."""
    say(f"viewer still at {viewer.url} (Ctrl-C to stop)")
    try:
        if stream.isatty():
            threading.Event().wait()
        else:
            stream.read()
    except (KeyboardInterrupt, OSError, ValueError):  # Ctrl-C, or an input that cannot be read
        pass
