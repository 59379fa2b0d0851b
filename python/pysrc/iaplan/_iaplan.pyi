"""Type stubs of the native module ``iaplan._iaplan`` (re-exported by ``iaplan``)."""

from os import PathLike
from typing import Any, Dict, Iterable, List, Optional, Tuple, TypedDict, Union

__version__: str

class _LaneRequired(TypedDict):
    center: float
    width: float

class Lane(_LaneRequired, total=False):
    """One lane of a request's (or a scenario's) ``road.lanes``, listed from the right.

    ``center`` is the lane centre's ``y`` on the straight road along +x; with
    ``road.reference`` it is the signed offset to the left of that line [m]. ``width`` [m].
    ``start`` and ``end`` (SPEC §14, optional) are the stations [m] where the lane begins (an
    on-ramp) and ends (a merge or an exit lane that leaves); absent, the lane exists before
    and after the road. A lane that ends ahead is left in time."""

    start: float
    end: float

class Route(TypedDict):
    """A route demand (SPEC §14, ``road.route``): be in lane ``lane`` (index from the right)
    by station ``by_station`` [m]; the lane must exist at that station."""

    lane: int
    by_station: float

class _RoadRequired(TypedDict):
    lanes: List[Lane]

class Road(_RoadRequired, total=False):
    """A request's ``road`` (SPEC §10, §14). Without ``reference``, ``route`` and lane
    ``start``/``end`` it is the straight road along +x of SPEC §10, planned exactly as before.

    ``reference`` is the road's reference line, ``[[x, y], ...]`` in driving order (world
    metres; at least two points, no repeated point, no NaN, turning by less than a right angle
    between consecutive segments): a curvature-continuous spline through the points, with the
    lanes' ``center`` offsets to its left. Radii below 250 m are refused (the planner's road
    frame). ``route`` is an optional :class:`Route`. Vehicle and ego ``x``, ``y`` stay world
    coordinates, and so does the response's trajectory. A bad field raises
    :class:`RequestError` naming it (``road.reference[3]``, ``road.lanes[1].end``,
    ``road.route.by_station``)."""

    reference: List[Tuple[float, float]]
    route: Route

Request = Dict[str, Any]
"""A SPEC §10 request: ``t``, ``reset``, ``road`` (a :class:`Road`: ``lanes[{center, width,
start?, end?}]`` from the right, optional ``reference`` ``[[x, y], ...]`` and ``route``
``{lane, by_station}``, SPEC §14), ``ego{x, y, heading, vx, vy, yaw_rate, steer, accel,
length?, width?}``, ``vehicles[{id, x, y, heading, speed, length, width}]``,
``desired_speed``, ``target_lane`` (None or a lane index, 0 = right; a ``road.route`` is
passed to the lane choice as the ego nears its station)."""

Response = Dict[str, Any]
"""A SPEC §10 response: ``status`` (``optimal`` | ``approximate`` | ``fallback``),
``target_lane``, ``trajectory[{t, x, y, heading, speed, accel, steer}]`` (times relative to
the request's ``t``), ``solve_ms``, plus ``fallback``, ``timings``, ``lanes``, ``warnings``,
``vehicles_considered`` and ``deadline`` (when a deadline was hit). ``accel`` is held from
each point (for the IA planner's ramping acceleration, the mean over the interval)."""

Summary = Dict[str, Any]
"""One closed-loop run's metrics (SPEC §8), as ``iaplan sim --json`` prints them."""

Settings = Dict[str, Any]
"""Planner settings: any of ``horizon_steps``, ``dt``, ``max_iter``, ``cold_max_iter``,
``collision_mode`` (``"instantaneous"`` | ``"swept"``), ``followers_yield``,
``limit_tolerance``, ``near_horizon_s``, ``soft_tolerance``, ``max_position_sigma``,
``max_lateral_sigma``."""

ScenarioLike = Union[Dict[str, Any], str, "PathLike[str]"]
"""A scenario: a dict in the scenario file's format, or a ``.toml``/``.json`` path. Its
``road`` takes the fields of :class:`Road` (``reference``, lane ``start``/``end``, ``route``)
beside ``length``; ``end_x`` is then a station."""

class RequestError(ValueError):
    """A request the service cannot use; the message names the field and its value."""

class SettingsError(ValueError):
    """Unknown or out-of-range planner settings; the message names the key."""

class ScenarioError(ValueError):
    """A scenario that does not parse or validate; the message names the field."""

class SimError(RuntimeError):
    """A closed-loop run that could not be done."""

class Planner:
    """Plans each request on its own, as ``iaplan plan`` does (no history, no warm start)."""

    def __init__(self, settings: Optional[Settings] = None) -> None: ...
    def plan(self, request: Request) -> Response:
        """Plans one request; raises :class:`RequestError` naming the field it cannot use."""
    def plan_json(self, request: str) -> str:
        """Plans one request given as JSON text; returns ``iaplan plan``'s output line."""

class Service:
    """The planning service of ``iaplan serve``: keeps each vehicle's history (for the
    Gaussian-process prediction), the warm start and the held lane within an episode."""

    def __init__(self, settings: Optional[Settings] = None) -> None: ...
    def plan(self, request: Request) -> Response:
        """Plans one request of the episode."""
    def plan_json(self, request: str) -> str:
        """Plans one request given as JSON text; returns the response line."""
    def handle_line(self, line: str) -> str:
        """Answers one protocol line as ``iaplan serve`` does (errors as ``{"error": ...}``)."""
    def reset(self) -> None:
        """Drops the episode's state."""

class Traffic:
    """The simulator's traffic of a scenario (IDM following, the ego included)."""

    def __init__(self, scenario: ScenarioLike) -> None: ...
    def observe(self, x: float, ahead: float = 300.0, behind: float = 100.0) -> List[Dict[str, Any]]:
        """The vehicles within ``[x - behind, x + ahead]`` in the request's ``vehicles`` form."""
    def step(self, t: float, dt: float, ego: Dict[str, float]) -> None:
        """Advances by ``dt`` from ``t``; ``ego`` has ``x, y, heading, speed, length, width``."""
    @property
    def cars(self) -> List[Dict[str, Any]]:
        """Every car still on the road."""

def run(scenario: ScenarioLike) -> Summary:
    """One closed-loop run of a scenario (a dict or a ``.toml``/``.json`` path): its summary."""

def e2(seeds: Union[range, Iterable[int]], jobs: int = 0) -> List[Summary]:
    """E2 over ``seeds`` with the IA planner, one summary per seed (``jobs`` 0: every core)."""

def aggregate(summaries: Iterable[Summary], planner: str = "iaplan") -> Dict[str, Any]:
    """The aggregate of ``iaplan e2 --json`` (one ``planners`` entry) over per-seed summaries,
    taken in seed order."""

def scenario(name: str, seed: int = 0) -> Dict[str, Any]:
    """A built-in scenario (``"s1"`` or ``"e2"``) as a dict in the scenario file's format."""

def s1_request() -> Request:
    """S1 as a planning request: what ``iaplan plan --s1`` prints."""
