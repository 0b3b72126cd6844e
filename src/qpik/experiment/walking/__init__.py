"""Walking experiments: a spec's ``[walk]`` table driven tick by tick
(:class:`~.driver.WalkDriver`) and reported (:mod:`.report`: the per-step table, the
walk's acceptance, the top view)."""

from .driver import WalkDriver as WalkDriver

__all__ = ["WalkDriver"]
