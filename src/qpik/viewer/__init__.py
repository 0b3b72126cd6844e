"""The interactive web viewer (``qpik serve``; ``docs/viewer.md``): the robot in a browser
through viser (``pip install 'qpik[viewer]'``), targets to drag, live task errors.

viser is imported only when a server starts, so ``import qpik`` works without it.
"""

from ._server import ViewerServer as ViewerServer
from ._server import ViewerUnavailable as ViewerUnavailable
from ._server import check_port as check_port
from ._server import prepare as prepare
from ._server import serve as serve
from ._session import ControlSession as ControlSession
from ._state import Snapshot as Snapshot

__all__ = [
    "ControlSession",
    "Snapshot",
    "ViewerServer",
    "ViewerUnavailable",
    "check_port",
    "prepare",
    "serve",
]
