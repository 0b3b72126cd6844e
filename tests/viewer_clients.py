"""Stand-in browsers for the viewer's tests: viser's websocket protocol, spoken as a page
speaks it (connect with viser's subprotocol, then report a camera, which is when viser
counts a client as connected)."""

from __future__ import annotations

from typing import Any


def connect_browser(port: int, *, close_timeout: float = 1.0) -> Any:
    """A websocket client connected to the viser server on loopback ``port``."""
    import msgspec
    import viser
    from viser import _messages
    from websockets.sync.client import connect

    protocol: Any = f"viser-v{viser.__version__}"
    ws = connect(
        f"ws://127.0.0.1:{port}",
        subprotocols=[protocol],
        max_size=None,
        close_timeout=close_timeout,
        open_timeout=10.0,
    )
    camera = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(2.0, 0.0, 1.0),
        fov=1.0,
        near=0.01,
        far=100.0,
        image_height=480,
        image_width=640,
        look_at=(0.0, 0.0, 0.5),
        up_direction=(0.0, 0.0, 1.0),
    )
    ws.send(msgspec.msgpack.encode(camera.as_serializable_dict()))
    return ws
