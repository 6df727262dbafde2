"""Inter-terminal transport (ITT) scheduling instances, ch. 7.3.1 of the thesis.

An :class:`ITTInstance` is plain data: berths and the distances over water between them,
the transport requests, the fleet and the scheduling settings. Every scheduler in
:mod:`waterborne.schedule` (the MILP, the speed assignment, the heuristics) and the
independent validator read the same object.

Node numbering of the virtual graph (ch. 7.3.1), used by all models in this package::

    0 .. K-1             start node o_v of vessel v (its start berth, zero service)
    K .. K+n-1           pickup node  p_r = K + r   (origin berth of request r, load +q_r)
    K+n .. K+2n-1        delivery node d_r = K+n+r  (destination berth, load -q_r)

The thesis also numbers one end node per vessel; end nodes have no location
(``d_ij = 0`` into them) and carry no decision, so instances do not number them and each
model adds what it needs.

Time windows per node (our reading of (7.10), both nodes of a request share the window of
the request): service may start at ``release_s`` at the earliest and must be complete by
``due_s``; ``max_wait_s`` bounds the time a vessel may wait at a node before service starts
(7.11) and ``max_delay_s`` bounds the time the service may finish after ``due_s`` (7.12).

Waiting (``ITTInstance.waiting``, beyond the thesis): ``"free"`` (default) makes the departure
delta_i a decision, delta_i >= sigma_i + s_i (the vessel may stay at the berth after its
service), and lets a vessel hold before a berth, a_j >= delta_i + d_ij / u + loss (it holds
outside the berth zone); a stay occupies its berth from a_i to delta_i. ``"arrival-only"`` is
the thesis's (7.9): delta_i = sigma_i + s_i and a_j = delta_i + d_ij / u + loss, so a vessel
waits only on arrival. A leg between two nodes at one berth takes no time either way,
a_j = delta_i (the vessel stays at the berth).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np

from waterborne.errors import WaterborneError
from waterborne.scenario.model import Scenario
from waterborne.scenario.settings import THESIS_WEIGHTS, WAITING_MODES

#: Weights c1..c6 of the objective (7.1), ch. 7.5 values (stated once, in
#: :data:`waterborne.scenario.settings.THESIS_WEIGHTS`): c1 per vessel deployed, c2 per kg*m
#: of (hull + cargo) mass moved, c3 per (m/s)^2 * m (the speed-energy term (7.21)), c4 per
#: second of vessel sojourn time, c5 per second of waiting (7.11), c6 per second of delay (7.12).
DEFAULT_WEIGHTS: dict[str, float] = {c: THESIS_WEIGHTS[c] for c in ("c1", "c2", "c3", "c4", "c5", "c6")}

#: Node kinds.
START, PICKUP, DELIVERY = "start", "pickup", "delivery"



def speed_levels(u_min: float, u_max: float, n_levels: int) -> np.ndarray:
    """Discrete speed levels of (7.21): midpoints of ``n_levels`` equal sub-intervals.

    ``[u_min, u_max]`` is cut into intervals of width ``(u_max - u_min)/n_u``; level r is
    the mean ``(u_r,min + u_r,max)/2`` of interval r.
    """
    if not (0.0 < u_min < u_max) or n_levels < 1:
        raise WaterborneError(
            f"speed levels: expected 0 < u_min < u_max and n_levels >= 1, got "
            f"u_min={u_min}, u_max={u_max}, n_levels={n_levels}"
        )
    width = (u_max - u_min) / n_levels
    return u_min + width * (np.arange(n_levels) + 0.5)


def _request_columns(requests, request_ids, origin, destination, volume_teu, release_s, due_s) -> tuple:
    """The requests as parallel sequences (ids, origin, destination, volume, release, due):
    from ``requests`` (a mapping per request) when given, else as passed; raises when
    neither names the requests."""
    if requests is not None:
        request_ids = [str(r["id"]) for r in requests]
        origin = [str(r["origin"]) for r in requests]
        destination = [str(r["destination"]) for r in requests]
        volume_teu = [float(r["volume_teu"]) for r in requests]
        release_s = [float(r["release_s"]) for r in requests]
        due_s = [float(r["due_s"]) for r in requests]
    if request_ids is None or origin is None or destination is None:
        raise WaterborneError("requests: expected `requests` or request_ids/origin/destination")
    return request_ids, origin, destination, volume_teu, release_s, due_s


def _fleet_ids(vessel_ids: Sequence[str] | None, start_ids: list[str], problems: list[str]) -> tuple[str, ...]:
    """Vessel ids (default V1, V2, ...): one per start berth, at least one."""
    if vessel_ids is None:
        vessel_ids = [f"V{k + 1}" for k in range(len(start_ids))]
    vessel_ids = tuple(str(v) for v in vessel_ids)
    if len(vessel_ids) != len(start_ids):
        problems.append(f"fleet: {len(vessel_ids)} vessel ids but {len(start_ids)} start berths")
    if len(vessel_ids) == 0:
        problems.append("fleet: expected at least one vessel")
    return vessel_ids


def _berth_indices(key: str, values: Sequence[str], berths: tuple[str, ...], problems: list[str]) -> np.ndarray:
    """Indices into ``berths`` of the berth ids ``values`` (0 where an id is unknown, which is a problem)."""
    bidx = {b: k for k, b in enumerate(berths)}
    out = np.zeros(len(values), dtype=int)
    for k, b in enumerate(values):
        if b not in bidx:
            problems.append(f"{key}[{k}]: berth {b!r} is not one of {list(berths)}")
        else:
            out[k] = bidx[b]
    return out


def _vector(key: str, value: Any, length: int, problems: list[str]) -> np.ndarray:
    """``value`` as ``length`` finite floats (a scalar is repeated)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(length, float(arr))
    if arr.shape != (length,):
        problems.append(f"{key}: expected {length} values, got shape {arr.shape}")
        return np.zeros(length)
    if not np.all(np.isfinite(arr)):
        problems.append(f"{key}: expected finite numbers, got {arr.tolist()}")
    return arr


def _check_distances(dist: np.ndarray, n_berths: int, problems: list[str]) -> None:
    """The distance matrix: square over the berths, finite, non-negative, zero diagonal,
    distinct berths a positive distance apart."""
    if dist.shape != (n_berths, n_berths):
        problems.append(f"distance_m: expected a {n_berths}x{n_berths} matrix, got {dist.shape}")
    elif not np.all(np.isfinite(dist)) or np.any(dist < 0):
        problems.append("distance_m: expected finite non-negative distances")
    elif np.any(np.diag(dist) != 0):
        problems.append("distance_m: the diagonal (berth to itself) must be zero")
    else:
        off = dist + np.eye(n_berths)
        if np.any(off <= 0):
            problems.append("distance_m: distinct berths must be a positive distance apart")


def _checked_speed_levels(speed_levels_mps: Any, speed_range_mps: tuple[float, float] | None, problems: list[str]) -> np.ndarray:
    """The speed levels of (7.21), sorted (default: 5 levels over [2.57, 6.68] m/s), all
    positive and inside the continuous range (7.19) when one is given."""
    if speed_levels_mps is None:
        speed_levels_mps = speed_levels(2.57, 6.68, 5)
    lev = np.sort(np.asarray(speed_levels_mps, dtype=float).ravel())
    if lev.size == 0 or np.any(lev <= 0):
        problems.append(f"speed_levels_mps: expected positive speeds, got {lev.tolist()}")
    elif speed_range_mps is not None and not (0 < speed_range_mps[0] <= lev[0] and lev[-1] <= speed_range_mps[1]):
        problems.append(
            f"speed_range_mps: expected 0 < u_min <= lowest level <= highest level <= u_max, "
            f"got {tuple(speed_range_mps)} for levels {lev.tolist()}"
        )
    return lev


def _check_requests(request_ids, origin, destination, q, rel, due, srv, problems: list[str]) -> None:
    """Per request: positive volume, a window that holds both services
    (t_max >= t_min + 2 s), distinct origin and destination, non-negative service; unique ids."""
    n = len(request_ids)
    for r in range(n):
        rid = request_ids[r]
        if q[r] <= 0:
            problems.append(f"request {rid}: volume_teu must be > 0, got {q[r]}")
        if due[r] < rel[r] + 2 * srv[r] and np.isfinite(due[r]):
            problems.append(
                f"request {rid}: due_s={due[r]} leaves no time for pickup and delivery "
                f"service after release_s={rel[r]} (2 x service {srv[r]} s)"
            )
        if origin[r] == destination[r]:
            problems.append(f"request {rid}: origin and destination are the same berth {origin[r]!r}")
        if srv[r] < 0:
            problems.append(f"request {rid}: service_s must be >= 0, got {srv[r]}")
    if len(set(request_ids)) != n:
        problems.append("requests: ids must be unique")


def _check_settings(positive: dict[str, Any], non_negative: dict[str, Any], problems: list[str]) -> None:
    """Settings that must be > 0 (capacity, masses) and >= 0 (T, w_max, d_max)."""
    for key, val in positive.items():
        if not (float(val) > 0):
            problems.append(f"{key}: expected > 0, got {val}")
    for key, val in non_negative.items():
        if not (float(val) >= 0):
            problems.append(f"{key}: expected >= 0, got {val}")


@dataclass(frozen=True)
class Weights:
    """Weights c1..c6 of the scheduling objective (7.1) (c3..c6 are reused by (7.34))."""

    c1: float = DEFAULT_WEIGHTS["c1"]
    c2: float = DEFAULT_WEIGHTS["c2"]
    c3: float = DEFAULT_WEIGHTS["c3"]
    c4: float = DEFAULT_WEIGHTS["c4"]
    c5: float = DEFAULT_WEIGHTS["c5"]
    c6: float = DEFAULT_WEIGHTS["c6"]

    @classmethod
    def from_mapping(cls, values: Mapping[str, float] | None) -> "Weights":
        """Take c1..c6 from a mapping (extra keys such as c7..c9 are ignored)."""
        values = dict(values or {})
        kw = {k: float(values[k]) for k in ("c1", "c2", "c3", "c4", "c5", "c6") if k in values}
        return cls(**kw)


@dataclass(frozen=True, eq=False)
class ITTInstance:
    """One ITT scheduling problem (ch. 7.3): berths, distances, requests, fleet, settings.

    Arrays are numpy; indices into ``berths`` identify berths. All values SI, full scale.
    Build one with :meth:`from_arrays` (validated) or :meth:`from_scenario`.
    """

    name: str
    berths: tuple[str, ...]
    distance_m: np.ndarray  # (B, B) route lengths over water, zero diagonal
    request_ids: tuple[str, ...]
    origin: np.ndarray  # (n,) berth index of the pickup
    destination: np.ndarray  # (n,) berth index of the delivery
    volume_teu: np.ndarray  # (n,) q_r
    release_s: np.ndarray  # (n,) t_min of both nodes of request r
    due_s: np.ndarray  # (n,) t_max of both nodes of request r
    service_s: np.ndarray  # (n,) s_r at pickup and at delivery
    vessel_ids: tuple[str, ...]
    start_berth: np.ndarray  # (K,) berth index where each vessel starts
    capacity_teu: float  # Q
    empty_mass_kg: float  # m
    container_mass_kg: float  # m_c per TEU
    speed_levels_mps: np.ndarray  # (n_u,) ascending, (7.21)
    berth_interval_s: float  # T of (7.15)
    max_wait_s: float  # w_max (7.11)
    max_delay_s: float  # d_max (7.12)
    weights: Weights = field(default_factory=Weights)
    start_time_s: float = 0.0  # no vessel leaves its start berth before this time
    speed_min_mps: float | None = None  # continuous range (7.19); None: lowest level
    speed_max_mps: float | None = None  # None: highest level
    # (B, B) time lost on each lane against sailing all of it at the cruise speed (speeding
    # up from rest, braking to rest, slowing for corners): a leg of d > 0 at speed u takes
    # d / u + loss. None: no loss, the thesis's model (7.9).
    lane_loss_s: np.ndarray | None = None
    # "free": departure >= service end and holding before a berth; "arrival-only": (7.9)
    waiting: str = "free"
    # the distance ell a hull sails from a berth point until it is out of the berth's zone, where the
    # berth zones set T (:func:`~waterborne.schedule.travel_times.zone_interval`): T counts that exit
    # at the top speed, and the real-time problem adds ell / u - ell / u_max for a leaver at u
    # (:mod:`~waterborne.schedule.speed_assignment`). 0: T alone, the thesis's rule (7.15).
    zone_exit_m: float = 0.0

    def __post_init__(self) -> None:
        if self.waiting not in WAITING_MODES:
            raise WaterborneError(
                f"ITT instance {self.name!r}: waiting = {self.waiting!r}: expected one of {', '.join(WAITING_MODES)}"
            )

    @property
    def free_waiting(self) -> bool:
        """True when departures are decisions and vessels may hold before a berth (``waiting = "free"``)."""
        return self.waiting == "free"

    @property
    def speed_range_mps(self) -> tuple[float, float]:
        """[u_min, u_max] of (7.19) for continuous speeds (the level range by default)."""
        lo = float(self.speed_levels_mps[0]) if self.speed_min_mps is None else float(self.speed_min_mps)
        hi = float(self.speed_levels_mps[-1]) if self.speed_max_mps is None else float(self.speed_max_mps)
        return lo, hi

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        *,
        berths: Sequence[str],
        distance_m: Any,
        requests: Sequence[Mapping[str, Any]] | None = None,
        request_ids: Sequence[str] | None = None,
        origin: Sequence[str] | None = None,
        destination: Sequence[str] | None = None,
        volume_teu: Any = None,
        release_s: Any = None,
        due_s: Any = None,
        service_s: Any = 120.0,
        vessel_ids: Sequence[str] | None = None,
        start_berth: Sequence[str] = (),
        capacity_teu: float = 4.0,
        empty_mass_kg: float = 8.1634e6,
        container_mass_kg: float = 24000.0,
        speed_levels_mps: Any = None,
        berth_interval_s: float = 60.0,
        max_wait_s: float = 600.0,
        max_delay_s: float = 600.0,
        weights: Weights | Mapping[str, float] | None = None,
        name: str = "itt",
        start_time_s: float = 0.0,
        speed_range_mps: tuple[float, float] | None = None,
        waiting: str = "free",
    ) -> "ITTInstance":
        """Build and validate an instance from berth ids and plain sequences.

        Requests may be given as ``requests=[{"id", "origin", "destination", "volume_teu",
        "release_s", "due_s"}, ...]`` or as the parallel sequences ``request_ids``,
        ``origin``, ``destination`` (berth ids), ``volume_teu``, ``release_s``, ``due_s``.
        ``start_berth`` lists one berth id per vessel. Raises :class:`WaterborneError`
        naming every problem found (berths, fleet, berth ids, vectors, distances, speed
        levels, requests, settings: one check each, in this order).
        """
        berths = tuple(str(b) for b in berths)
        problems: list[str] = []
        if len(set(berths)) != len(berths):
            problems.append(f"berths: ids must be unique, got {list(berths)}")
        request_ids, origin, destination, volume_teu, release_s, due_s = _request_columns(
            requests, request_ids, origin, destination, volume_teu, release_s, due_s
        )
        n = len(request_ids)
        start_ids = [str(b) for b in start_berth]
        vessel_ids = _fleet_ids(vessel_ids, start_ids, problems)
        o = _berth_indices("origin", origin, berths, problems)
        d = _berth_indices("destination", destination, berths, problems)
        sb = _berth_indices("start_berth", start_ids, berths, problems)
        q = _vector("volume_teu", volume_teu, n, problems)
        rel = _vector("release_s", release_s, n, problems)
        due = _vector("due_s", due_s, n, problems)
        srv = _vector("service_s", service_s, n, problems)
        dist = np.asarray(distance_m, dtype=float)
        _check_distances(dist, len(berths), problems)
        lev = _checked_speed_levels(speed_levels_mps, speed_range_mps, problems)
        _check_requests(request_ids, origin, destination, q, rel, due, srv, problems)
        _check_settings(
            {"capacity_teu": capacity_teu, "empty_mass_kg": empty_mass_kg, "container_mass_kg": container_mass_kg},
            {"berth_interval_s": berth_interval_s, "max_wait_s": max_wait_s, "max_delay_s": max_delay_s},
            problems,
        )
        if waiting not in WAITING_MODES:
            problems.append(f"waiting: expected one of {', '.join(WAITING_MODES)}, got {waiting!r}")
        if problems:
            raise WaterborneError(f"ITT instance {name!r}: " + "; ".join(problems))
        if not isinstance(weights, Weights):
            weights = Weights.from_mapping(weights)
        return cls(
            name=name,
            berths=berths,
            distance_m=dist,
            request_ids=tuple(str(r) for r in request_ids),
            origin=o,
            destination=d,
            volume_teu=q,
            release_s=rel,
            due_s=due,
            service_s=srv,
            vessel_ids=vessel_ids,
            start_berth=sb,
            capacity_teu=float(capacity_teu),
            empty_mass_kg=float(empty_mass_kg),
            container_mass_kg=float(container_mass_kg),
            speed_levels_mps=lev,
            berth_interval_s=float(berth_interval_s),
            max_wait_s=float(max_wait_s),
            max_delay_s=float(max_delay_s),
            weights=weights,
            start_time_s=float(start_time_s),
            speed_min_mps=None if speed_range_mps is None else float(speed_range_mps[0]),
            speed_max_mps=None if speed_range_mps is None else float(speed_range_mps[1]),
            waiting=str(waiting),
        )

    @classmethod
    def from_scenario(cls, scn: Scenario) -> "ITTInstance":
        """Adapt a :class:`waterborne.scenario.Scenario` with ``requests`` and ``scheduling``.

        Berths: every berth named by a request or a vessel's ``start_berth`` (in the
        scenario's berth order); distances from ``scn.distance_matrix(ids)``.
        Empty mass m is the full-scale hull mass of ``scn.vessel_type.params``.
        """
        where = f"scenario {scn.source or scn.name}"
        st = scn.scheduling
        if st is None:
            raise WaterborneError(f"{where}: key [scheduling]: expected a scheduling section for ch. 7")
        reqs = scn.requests
        if not reqs:
            raise WaterborneError(f"{where}: key [[requests]]: expected at least one request")
        used = set()
        for r in reqs:
            used.add(r.origin)
            used.add(r.destination)
        starts = []
        for v in scn.vessels:
            if v.start_berth is None:
                raise WaterborneError(f"{where}: vessel {v.id}: key start_berth: expected a berth id")
            starts.append(v.start_berth)
            used.add(v.start_berth)
        ids = [b for b in scn.berths if b in used] + sorted(b for b in used if b not in scn.berths)
        unknown = [b for b in ids if b not in scn.berths]
        if unknown:
            raise WaterborneError(f"{where}: berths {unknown} are used but not defined under [berths]")
        dist = np.asarray(scn.distance_matrix(ids), dtype=float)
        vt = scn.vessel_type
        mass = float(vt.params.m)
        cap = st.capacity_teu or vt.capacity_teu
        service = float(st.service_time_s)
        return cls.from_arrays(
            name=str(scn.name),
            berths=ids,
            distance_m=dist,
            requests=[
                {
                    "id": r.id,
                    "origin": r.origin,
                    "destination": r.destination,
                    "volume_teu": r.volume_teu,
                    "release_s": r.release_s,
                    "due_s": r.due_s,
                }
                for r in reqs
            ],
            service_s=service,
            vessel_ids=[v.id for v in scn.vessels],
            start_berth=starts,
            capacity_teu=float(cap),
            empty_mass_kg=mass,
            container_mass_kg=float(vt.container_mass_kg),
            speed_levels_mps=np.asarray(st.speed_levels_mps, dtype=float),
            berth_interval_s=float(st.berth_interval_s),
            waiting=str(st.waiting),
            max_wait_s=float(st.max_wait_s),
            max_delay_s=float(st.max_delay_s),
            weights=Weights.from_mapping(st.weights),
            speed_range_mps=(
                None
                if st.speed_min_mps is None or st.speed_max_mps is None
                else (float(st.speed_min_mps), float(st.speed_max_mps))
            ),
        )

    # ------------------------------------------------------------------ sizes and nodes
    @property
    def n_requests(self) -> int:
        """n = |R|."""
        return len(self.request_ids)

    @property
    def n_vessels(self) -> int:
        """K = |V|."""
        return len(self.vessel_ids)

    @property
    def n_nodes(self) -> int:
        """Start, pickup and delivery nodes: K + 2n (end nodes are not numbered)."""
        return self.n_vessels + 2 * self.n_requests

    def pickup(self, r: int) -> int:
        """Node of the pickup of request r."""
        return self.n_vessels + r

    def delivery(self, r: int) -> int:
        """Node of the delivery of request r (thesis: i + n_r)."""
        return self.n_vessels + self.n_requests + r

    def node_kind(self, i: int) -> str:
        """'start', 'pickup' or 'delivery'."""
        K, n = self.n_vessels, self.n_requests
        if i < K:
            return START
        return PICKUP if i < K + n else DELIVERY

    def node_request(self, i: int) -> int | None:
        """Request index of a pickup/delivery node, None for a start node."""
        K, n = self.n_vessels, self.n_requests
        if i < K:
            return None
        return (i - K) % n

    @property
    def node_berth(self) -> np.ndarray:
        """L of ch. 7.3.1: berth index of every numbered node, shape (K+2n,)."""
        return np.concatenate([self.start_berth, self.origin, self.destination]).astype(int)

    @property
    def node_load(self) -> np.ndarray:
        """q_i: +q_r at pickups, -q_r at deliveries, 0 at start nodes."""
        return np.concatenate([np.zeros(self.n_vessels), self.volume_teu, -self.volume_teu])

    @property
    def node_service(self) -> np.ndarray:
        """s_i: service time of each node (0 at start nodes)."""
        return np.concatenate([np.zeros(self.n_vessels), self.service_s, self.service_s])

    @property
    def node_release(self) -> np.ndarray:
        """t_i,min: earliest service start (the request's release; start_time_s at starts)."""
        return np.concatenate(
            [np.full(self.n_vessels, self.start_time_s), self.release_s, self.release_s]
        )

    @property
    def node_due(self) -> np.ndarray:
        """t_i,max: latest service completion (the request's due; +inf at starts)."""
        return np.concatenate([np.full(self.n_vessels, np.inf), self.due_s, self.due_s])

    def node_distance(self) -> np.ndarray:
        """d_ij between numbered nodes, (K+2n, K+2n), from the berth distance matrix."""
        L = self.node_berth
        return self.distance_m[np.ix_(L, L)]

    @property
    def lane_loss(self) -> np.ndarray:
        """(B, B) time loss per lane (zeros for the thesis's model d_ij / u, (7.9))."""
        if self.lane_loss_s is None:
            return np.zeros_like(self.distance_m)
        return self.lane_loss_s

    def node_loss(self) -> np.ndarray:
        """Lane time loss between numbered nodes, (K+2n, K+2n); 0 between nodes at one berth."""
        L = self.node_berth
        return self.lane_loss[np.ix_(L, L)]

    def with_lane_loss(self, loss_s: Any) -> "ITTInstance":
        """A copy whose legs take d / u + loss_s[a, b] (a (B, B) matrix, seconds, >= 0)."""
        loss = np.asarray(loss_s, dtype=float)
        B = len(self.berths)
        if loss.shape != (B, B) or not np.all(np.isfinite(loss)) or np.any(loss < 0.0):
            raise WaterborneError(
                f"instance {self.name}: lane_loss_s: expected a {B}x{B} matrix of finite "
                f"non-negative seconds, got shape {loss.shape}"
            )
        loss = loss.copy()
        np.fill_diagonal(loss, 0.0)
        return replace(self, lane_loss_s=loss)

    def node_label(self, i: int) -> str:
        """Readable name: 'start V1', 'pickup 3', 'delivery 3'."""
        kind = self.node_kind(i)
        if kind == START:
            return f"start {self.vessel_ids[i]}"
        return f"{kind} {self.request_ids[self.node_request(i)]}"

    @property
    def horizon_s(self) -> float:
        """Latest time any service may end: max due + max delay."""
        return float(np.max(self.due_s) + self.max_delay_s) if self.n_requests else self.start_time_s

    def subset(self, requests: Sequence[int], name: str | None = None) -> "ITTInstance":
        """The same port and fleet with only the given requests (indices), in that order."""
        idx = np.asarray(list(requests), dtype=int)
        return replace(
            self,
            name=name or f"{self.name}[{','.join(self.request_ids[i] for i in idx)}]",
            request_ids=tuple(self.request_ids[i] for i in idx),
            origin=self.origin[idx],
            destination=self.destination[idx],
            volume_teu=self.volume_teu[idx],
            release_s=self.release_s[idx],
            due_s=self.due_s[idx],
            service_s=self.service_s[idx],
        )

    def with_settings(self, **changes: Any) -> "ITTInstance":
        """A copy with some fields replaced (no re-validation of arrays)."""
        return replace(self, **changes)


def random_instance(
    rng: np.random.Generator,
    n_requests: int = 5,
    n_vessels: int = 2,
    n_berths: int = 5,
    *,
    extent_m: float = 6000.0,
    horizon_s: float = 2400.0,
    window_slack: tuple[float, float] = (1.3, 2.5),
    capacity_teu: float = 4.0,
    n_speed_levels: int = 3,
    same_start: bool = True,
    max_wait_s: float = 300.0,
    max_delay_s: float = 300.0,
    name: str | None = None,
) -> ITTInstance:
    """A seeded synthetic port: berths scattered in a square, routes 1.2x the straight line.

    Each request gets a window wide enough to sail origin to destination at the middle
    speed level with both services, times a random slack factor from ``window_slack``;
    volumes are 1 or 2 TEU. Intended for tests and benchmarks, not for realism.
    """
    xy = rng.uniform(0.0, extent_m, size=(n_berths, 2))
    # keep berths at least 300 m apart so that every leg has a real length
    for _ in range(50):
        dd = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(dd, np.inf)
        if dd.min() >= 300.0:
            break
        xy = rng.uniform(0.0, extent_m, size=(n_berths, 2))
    dist = 1.2 * np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(dist, 0.0)
    berths = tuple(f"B{k + 1}" for k in range(n_berths))
    levels = speed_levels(2.57, 6.68, n_speed_levels)
    u_mid = float(np.median(levels))
    service = 120.0
    reqs = []
    for r in range(n_requests):
        o, d = rng.choice(n_berths, size=2, replace=False)
        need = dist[o, d] / u_mid + 2 * service
        width = need * rng.uniform(*window_slack)
        release = rng.uniform(0.0, max(horizon_s - width, 1.0))
        reqs.append(
            {
                "id": str(r + 1),
                "origin": berths[o],
                "destination": berths[d],
                "volume_teu": float(rng.integers(1, 3)),
                "release_s": round(float(release), 1),
                "due_s": round(float(release + width), 1),
            }
        )
    reqs.sort(key=lambda q: q["release_s"])
    for k, q in enumerate(reqs):
        q["id"] = str(k + 1)
    if same_start:
        starts = [berths[0]] * n_vessels
    else:
        starts = [berths[int(k)] for k in rng.integers(0, n_berths, size=n_vessels)]
    return ITTInstance.from_arrays(
        name=name or f"random-{n_requests}r-{n_vessels}v",
        berths=berths,
        distance_m=dist,
        requests=reqs,
        start_berth=starts,
        capacity_teu=capacity_teu,
        speed_levels_mps=levels,
        max_wait_s=max_wait_s,
        max_delay_s=max_delay_s,
    )
