"""The IA Planner from Python.

Everything here is the Rust library ``iaplan`` behind a thin PyO3 layer, the same code the
``iaplan`` command runs:

* :class:`Planner` answers one SPEC §10 planning request (a dict) with one response dict, as
  ``iaplan plan`` does; :class:`Service` keeps an episode's state between requests, as
  ``iaplan serve`` does.
* :func:`run` drives one scenario in closed loop and returns its summary (``iaplan sim``);
  :func:`e2` runs the paper's dense-traffic experiment over seeds and :func:`aggregate`
  merges per-seed summaries into the table of ``iaplan e2``.
* :class:`Traffic` is the simulator's traffic, for clients that move the ego themselves.

Bad input raises :class:`RequestError`, :class:`ScenarioError` or :class:`SettingsError`
(all ``ValueError``), whose message names the field and its value.
"""

from ._iaplan import (
    Planner,
    RequestError,
    ScenarioError,
    Service,
    SettingsError,
    SimError,
    Traffic,
    __version__,
    aggregate,
    e2,
    run,
    s1_request,
    scenario,
)

__all__ = [
    "Planner",
    "RequestError",
    "ScenarioError",
    "Service",
    "SettingsError",
    "SimError",
    "Traffic",
    "__version__",
    "aggregate",
    "e2",
    "run",
    "s1_request",
    "scenario",
]
