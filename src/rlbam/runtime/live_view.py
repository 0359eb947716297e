"""The live view: the room from above in a browser, at the decision rate (``rlbam run --view``).

A ``websockets`` server (its asyncio implementation) in a thread of its own, on 127.0.0.1,
serves the page and its script and style from the package (``runtime/view/``: no CDN, nothing
beyond localhost) and pushes each tick's frame as JSON over a websocket at ``/ws``.

The 30 Hz loop never waits for it: :meth:`LiveView.publish` stores the newest frame and wakes
the server's event loop (``call_soon_threadsafe``), nothing more. Each browser is sent the
newest frame whenever it has taken the previous one, so a slow or closed browser misses
frames, never ticks; ``frames_dropped`` counts the frames a browser never got.

:func:`view_frame` turns a tick (the perceived scene, the decision, the truth if known) into a
frame: persons with slot, id, cue, EAM and EA, the proxemic zone limits, the object, the chosen
target, the policy's proposal while the dwell rule holds, stale and oversight states, the true
target and the running accuracy.
"""

from __future__ import annotations

import asyncio
import json
import threading
from dataclasses import dataclass
from importlib import resources
from typing import Any

from rlbam.world.saliency import PAPER, SaliencyProfile, object_saliency, person_saliency
from rlbam.world.scene import Scene

ASSETS = {"/": ("index.html", "text/html; charset=utf-8"), "/index.html": ("index.html", "text/html; charset=utf-8"),
          "/view.js": ("view.js", "text/javascript; charset=utf-8"), "/view.css": ("view.css", "text/css; charset=utf-8")}
DEFAULT_PORT = 8765


def _asset(name: str) -> bytes:
    return resources.files("rlbam.runtime").joinpath("view", name).read_bytes()


@dataclass
class RunningAccuracy:
    """Correct policy/hold ticks among those with a truth, as the view shows it."""

    correct: int = 0
    n: int = 0

    def add(self, target: str, truth: str | None, source: str) -> None:
        if truth is not None and source in ("policy", "hold"):
            self.n += 1
            self.correct += target == truth


def view_frame(scene: Scene | None, decision: Any, *, tick: int, truth: str | None = None,
               accuracy: RunningAccuracy | None = None, ids: dict[str, int] | None = None,
               profile: SaliencyProfile = PAPER) -> dict[str, Any]:
    """One tick as the page draws it (plain JSON types)."""
    by_slot = {slot: pid for pid, slot in (ids or {}).items()}
    persons = []
    obj = None
    if scene is not None:
        for p in scene.persons:
            persons.append({"slot": p.slot, "id": by_slot.get(p.slot), "x": round(p.x, 3), "y": round(p.y, 3),
                            "theta": round(p.theta_deg, 1), "activity": p.activity, "eam": round(p.eam, 1),
                            "ea": round(person_saliency(p, profile).ea, 3), "target": p.target})
        if scene.object is not None:
            obj = {"x": round(scene.object.x, 3), "y": round(scene.object.y, 3),
                   "ea": round(object_saliency(scene, profile).ea, 3)}
    return {
        "tick": tick, "t": decision.t, "persons": persons, "object": obj,
        "zones": [profile.personal_limit_m, profile.social_limit_m],
        "target": decision.target, "proposal": decision.proposal, "source": decision.source,
        "oversight": bool(decision.oversight), "confidence": decision.confidence, "margin": decision.margin,
        "look_at": [round(v, 3) for v in decision.look_at], "truth": truth,
        "accuracy": None if accuracy is None or accuracy.n == 0 else {"correct": accuracy.correct, "n": accuracy.n},
    }



def _settle(future: Any) -> None:
    """Resolve ``future`` unless it already is (on its event loop's thread)."""
    if not future.done():
        future.set_result(None)


class LiveView:
    """The page's server, in its own thread; :meth:`publish` never blocks the caller."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1") -> None:
        self.host, self.requested_port = host, port
        self.port: int | None = None
        self.frame: dict[str, Any] | None = None
        self.version = 0
        self.published = 0
        self.frames_sent = 0
        self.frames_dropped = 0
        self.clients = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._changed: asyncio.Event | None = None
        self._stop: asyncio.Future | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    # ------------------------------------------------------------------ the loop's side
    def start(self, timeout_s: float = 10.0) -> LiveView:
        self._thread = threading.Thread(target=self._run, name="rlbam-live-view", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise OSError(f"the live view's server did not start on {self.host}:{self.requested_port} in {timeout_s:g} s")
        if self._error is not None:
            raise OSError(f"the live view cannot serve on {self.host}:{self.requested_port}: {self._error}")
        return self

    def publish(self, frame: dict[str, Any]) -> None:
        """The newest frame (built fresh each tick, never changed after); wakes the server."""
        self.frame = frame
        self.version += 1
        self.published += 1
        loop = self._loop
        if loop is not None and self._changed is not None:
            try:
                loop.call_soon_threadsafe(self._changed.set)
            except RuntimeError:  # the server's loop has closed: nobody to show it to
                pass

    def close(self, timeout_s: float = 5.0) -> None:
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None:
            try:
                loop.call_soon_threadsafe(_settle, stop)
            except RuntimeError:
                pass
        if self._thread is not None:
            self._thread.join(timeout_s)

    # ----------------------------------------------------------------- the server side
    def _run(self) -> None:
        try:
            asyncio.run(self._serve())
        except BaseException as exc:  # noqa: BLE001 - reported by start(), the thread just ends
            self._error = exc
            self._ready.set()

    async def _serve(self) -> None:
        from websockets.asyncio.server import serve

        self._loop = asyncio.get_running_loop()
        self._changed = asyncio.Event()
        self._stop = self._loop.create_future()
        async with serve(self._client, self.host, self.requested_port, process_request=self._http,
                         compression=None) as server:
            self.port = next(iter(server.sockets)).getsockname()[1]
            self._ready.set()
            await self._stop

    def _http(self, connection: Any, request: Any) -> Any:
        """The page's files for plain HTTP requests; None lets /ws become a websocket."""
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        path = request.path.split("?", 1)[0]
        if path == "/ws":
            return None
        if path not in ASSETS:
            return connection.respond(404, f"not found: {path}\n")
        name, kind = ASSETS[path]
        body = _asset(name)
        headers = Headers([("Content-Type", kind), ("Content-Length", str(len(body))), ("Cache-Control", "no-store"),
                           ("X-Content-Type-Options", "nosniff")])
        return Response(200, "OK", headers, body)

    async def _client(self, websocket: Any) -> None:
        from websockets.exceptions import ConnectionClosed

        self.clients += 1
        sent_version = 0
        cached: tuple[int, str] | None = None
        changed = self._changed
        assert changed is not None
        try:
            while True:
                if self.version == sent_version:
                    changed.clear()
                    if self.version == sent_version:
                        await changed.wait()
                    continue
                version, frame = self.version, self.frame
                if sent_version:
                    self.frames_dropped += max(0, version - sent_version - 1)
                if cached is None or cached[0] != version:
                    cached = (version, json.dumps(frame, separators=(",", ":"), allow_nan=False, default=str))
                await websocket.send(cached[1])  # waits for this browser only; newer frames replace older
                self.frames_sent += 1
                sent_version = version
        except ConnectionClosed:
            pass
        finally:
            self.clients -= 1


class ViewSource:
    """A source that remembers the newest scene it handed out (for the view), otherwise the same."""

    def __init__(self, source: Any) -> None:
        self._source = source
        self.last: Scene | None = None

    def poll(self, now: float):
        scene, skipped = self._source.poll(now)
        if scene is not None:
            self.last = scene
        return scene, skipped

    def frames(self):
        for item in self._source.frames():
            if isinstance(item, Scene):
                self.last = item
            yield item

    def __getattr__(self, name: str) -> Any:  # exhausted, dropped, take_gaps, name, close, ...
        return getattr(self._source, name)


class ViewSink:
    """A sink that also shows each decision in the live view, on the scene it was made on."""

    def __init__(self, sink: Any, view: LiveView, source: ViewSource, truth_of=None,
                 profile: SaliencyProfile = PAPER) -> None:
        self._sink, self.view, self.source = sink, view, source
        self.truth_of = truth_of  # scene time -> true target, or None
        self.profile = profile
        self.accuracy = RunningAccuracy()
        self.tick = 0

    def write(self, decision: Any) -> None:
        self._sink.write(decision)
        self.tick += 1
        scene = self.source.last
        truth = None
        if self.truth_of is not None and scene is not None and decision.source != "stale":
            truth = self.truth_of(scene.t)
        self.accuracy.add(decision.target, truth, decision.source)
        try:
            self.view.publish(view_frame(scene, decision, tick=self.tick, truth=truth, accuracy=self.accuracy,
                                         profile=self.profile))
        except Exception:  # noqa: BLE001 - the view must never stop the robot
            pass

    def __getattr__(self, name: str) -> Any:  # broken, lost, error, close
        return getattr(self._sink, name)
