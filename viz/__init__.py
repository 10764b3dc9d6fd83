"""Writing runs to Rerun: the static meshed track, the moving car, the EMRAC time series
and a default blueprint laid out like the thesis figures. Reads traces; never steps a
simulation."""

from .recorder import RunView, record_runs, viewer_listening

__all__ = ["RunView", "record_runs", "viewer_listening"]
