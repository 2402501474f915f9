"""A small rosbridge-protocol server for the tests (the real rosbridge_server needs ROS, which
cannot run here): JSON over a websocket on localhost, the ops ``advertise``, ``publish``,
``subscribe`` and ``unsubscribe`` of rosbridge's protocol v2.  A test gives ``on_publish``
(topic, msg) to play the robot, and publishes its replies with :meth:`FakeRosbridge.publish`.
"""

from __future__ import annotations

import asyncio
import base64
import json
import queue
import threading
import time

import numpy as np
from websockets.asyncio.server import serve


def stamp(ns: int | None = None) -> dict:
    ns = time.time_ns() if ns is None else ns
    return {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": "camera"}


def image_msg(pixels: np.ndarray, encoding: str, ns: int | None = None) -> dict:
    """A ``sensor_msgs/Image`` as rosbridge sends it (its bytes base64 in ``data``)."""
    px = np.ascontiguousarray(pixels)
    return {
        "header": stamp(ns),
        "height": px.shape[0],
        "width": px.shape[1],
        "encoding": encoding,
        "is_bigendian": 0,
        "step": px.nbytes // px.shape[0],
        "data": base64.b64encode(px.tobytes()).decode(),
    }


def camera_info_msg(intrinsics, width: int, height: int) -> dict:
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    return {
        "header": stamp(),
        "width": width,
        "height": height,
        "k": [fx, 0, cx - 0.5, 0, fy, cy - 0.5, 0, 0, 1],
    }


def pose_msg(x: float, y: float, yaw: float) -> dict:
    return {
        "header": stamp(),
        "pose": {
            "position": {"x": x, "y": y, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": np.sin(yaw / 2), "w": np.cos(yaw / 2)},
        },
    }


class FakeRosbridge:
    """The server on a free localhost port (``.port``), in its own thread; ``.received`` lists
    every (op, topic, msg) the client sent."""

    def __init__(self, on_publish=None):
        self.on_publish = on_publish or (lambda topic, msg: None)
        self.received: list[tuple[str, str, dict | None]] = []
        self.subscribers: dict[str, set] = {}
        self.commands: queue.Queue = queue.Queue()  # on_publish runs in order, off the loop
        threading.Thread(target=self._robot, daemon=True).start()
        self.loop = asyncio.new_event_loop()
        started = threading.Event()
        self.thread = threading.Thread(target=self._serve, args=(started,), daemon=True)
        self.thread.start()
        if not started.wait(10):
            raise RuntimeError("the fake rosbridge did not start")

    def _serve(self, started: threading.Event) -> None:
        asyncio.set_event_loop(self.loop)

        async def main():
            async with serve(self._client, "localhost", 0) as server:
                self.port = server.sockets[0].getsockname()[1]
                self._stop = asyncio.Event()
                started.set()
                await self._stop.wait()

        self.loop.run_until_complete(main())

    def _robot(self) -> None:
        while (item := self.commands.get()) is not None:
            self.on_publish(*item)

    async def _client(self, ws) -> None:
        try:
            async for text in ws:
                op = json.loads(text)
                topic = op.get("topic", "")
                self.received.append((op["op"], topic, op.get("msg")))
                if op["op"] == "subscribe":
                    self.subscribers.setdefault(topic, set()).add(ws)
                elif op["op"] == "unsubscribe":
                    self.subscribers.get(topic, set()).discard(ws)
                elif op["op"] == "publish":
                    await self._send(topic, op["msg"])
                    self.commands.put((topic, op["msg"]))
        finally:
            for subs in self.subscribers.values():
                subs.discard(ws)

    async def _send(self, topic: str, msg: dict) -> None:
        text = json.dumps({"op": "publish", "topic": topic, "msg": msg})
        for ws in list(self.subscribers.get(topic, ())):
            await ws.send(text)

    def publish(self, topic: str, msg: dict) -> None:
        """Send ``msg`` to the topic's subscribers (from any thread; waits until sent)."""
        asyncio.run_coroutine_threadsafe(self._send(topic, msg), self.loop).result(10)

    def wait_subscribed(self, topic: str, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.subscribers.get(topic):
            if time.monotonic() > deadline:
                raise TimeoutError(f"nobody subscribed to {topic}")
            time.sleep(0.01)

    def close(self) -> None:
        self.commands.put(None)
        self.loop.call_soon_threadsafe(self._stop.set)
        self.thread.join(10)
