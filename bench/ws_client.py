"""A minimal websocket client for the dashboard benchmark: it connects to the viser server as a
browser would and counts the bytes and messages it is sent."""

from __future__ import annotations

import contextlib
import threading


class WsClient:
    """A websocket client speaking just enough of viser's protocol to count as a browser."""

    def __init__(self, port: int):
        import msgspec
        import viser
        import websockets.sync.client as wsc
        from viser import _messages as vm

        self.ws = wsc.connect(
            f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None
        )
        msg = vm.ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 3.0), fov=1.0, near=0.01, far=100.0,
            image_height=600, image_width=800, look_at=(0.0, 0.0, 0.0),
            up_direction=(0.0, 0.0, 1.0),
        )  # fmt: skip
        d = msg.as_serializable_dict()
        d["type"] = type(msg).__name__
        self.ws.send(msgspec.msgpack.encode(d))
        self.frames = 0
        self.bytes = 0
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        with contextlib.suppress(Exception):
            while True:
                m = self.ws.recv()
                self.frames += 1
                self.bytes += len(m)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.ws.close()
