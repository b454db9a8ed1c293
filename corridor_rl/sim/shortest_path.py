"""The exact shortest collision-free path of docs/design.md §6.3, the floor of every obstacle task.

The robot's centre moves in the corridor shrunk by r (r <= x <= W - r, y >= r) minus the
obstacle discs grown by r. In a convex container with disc obstacles a taut path is made of
straight segments tangent to the discs and arcs along them, ending perpendicular to the goal
line y = goal_y, or where that line meets a disc. So the graph below holds the optimum:

- nodes: the start; on every disc, the tangent points from the start, the tangent points of
  its four common tangents with every other disc, its leftmost and rightmost points (where a
  path leaves upwards) and the points where it crosses the goal line;
- edges: every straight segment between two nodes that enters no disc and no wall (a superset
  of the tangent segments), the arc between neighbouring nodes on a disc when that arc stays
  clear of the walls and the other discs (decided exactly, by angular intervals), and a
  straight climb from any node to the goal line.

Dijkstra over it gives the length, or infinity when the obstacles close the corridor.
"""

from __future__ import annotations

import functools
import heapq
import math
from dataclasses import dataclass

TWO_PI = 2.0 * math.pi
TOL = 1e-9  # relative to the corridor's size: touching is allowed, overlapping is not


@dataclass(frozen=True)
class Domain:
    """Where the robot's centre may be: inside the bounds, outside every (grown) disc."""

    x_min: float
    x_max: float
    y_min: float
    goal_y: float
    discs: tuple[tuple[float, float, float], ...]  # (cx, cy, radius + robot_radius)

    @functools.cached_property
    def eps(self) -> float:
        return TOL * max(self.x_max, self.goal_y, 1.0)


@dataclass(frozen=True)
class Path:
    """The optimum: its length (inf if none) and a polyline to draw it (arcs sampled)."""

    length: float
    points: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class _Node:
    x: float
    y: float
    disc: int  # -1: the start
    angle: float  # on its disc, in [0, 2π)


def _angle(y: float, x: float) -> float:
    return math.atan2(y, x) % TWO_PI


def _angular_distance(a: float, b: float) -> float:
    return abs((a - b + math.pi) % TWO_PI - math.pi)


def _segment_clear(domain: Domain, ax: float, ay: float, bx: float, by: float) -> bool:
    """Whether the segment keeps out of every disc's interior (it may touch one)."""
    dx, dy = bx - ax, by - ay
    span = dx * dx + dy * dy
    for cx, cy, rho in domain.discs:
        t = 0.0 if span == 0 else max(0.0, min(1.0, ((cx - ax) * dx + (cy - ay) * dy) / span))
        if math.hypot(ax + t * dx - cx, ay + t * dy - cy) < rho - domain.eps:
            return False
    return True  # the bounds are convex: endpoints inside them keep the segment inside


def _inside_bounds(domain: Domain, x: float, y: float) -> bool:
    e = domain.eps
    return domain.x_min - e <= x <= domain.x_max + e and domain.y_min - e <= y <= domain.goal_y + e


def _forbidden_arcs(domain: Domain, i: int) -> list[tuple[float, float]]:
    """(centre angle, half-width) of the open arcs of disc i's circle that lie inside a wall
    or inside another disc."""
    cx, cy, rho = domain.discs[i]
    arcs = []

    def beyond(centre: float, k: float) -> None:  # the points with cos(t - centre) > k
        if k < 1.0:
            arcs.append((centre, math.pi if k <= -1.0 else math.acos(k)))

    beyond(math.pi, (cx - domain.x_min) / rho)  # x < x_min
    beyond(0.0, (domain.x_max - cx) / rho)  # x > x_max
    beyond(1.5 * math.pi, (cy - domain.y_min) / rho)  # y < y_min
    for j, (ox, oy, orho) in enumerate(domain.discs):
        if j == i:
            continue
        d = math.hypot(ox - cx, oy - cy)
        if d >= rho + orho or d + orho <= rho:  # apart, or disc j inside disc i
            continue
        if d + rho <= orho:  # this circle lies inside disc j
            arcs.append((0.0, math.pi))
            continue
        beyond(_angle(oy - cy, ox - cx), (rho * rho + d * d - orho * orho) / (2.0 * rho * d))
    return arcs


def _circle_point_tangents(disc, px: float, py: float) -> list[float]:
    cx, cy, rho = disc
    d = math.hypot(px - cx, py - cy)
    if d < rho:
        return []
    base, spread = _angle(py - cy, px - cx), math.acos(min(1.0, rho / d))
    return [(base + spread) % TWO_PI, (base - spread) % TWO_PI]


def _common_tangents(a, b) -> list[tuple[float, float]]:
    """(angle on a, angle on b) of the touching points of the up to four common tangents."""
    (ax, ay, ra), (bx, by, rb) = a, b
    dx, dy = bx - ax, by - ay
    d = math.hypot(dx, dy)
    out = []
    if d == 0:
        return out
    for sign in (1.0, -1.0):  # outer tangents, then inner ones (the line between the discs)
        rb_signed = sign * rb
        h = (ra - rb_signed) / d
        if abs(h) > 1.0:
            continue
        root = math.sqrt(max(0.0, 1.0 - h * h))
        for turn in (1.0, -1.0):
            nx = (dx * h - turn * dy * root) / d
            ny = (dy * h + turn * dx * root) / d
            angle_b = _angle(ny, nx) if sign > 0 else _angle(-ny, -nx)
            out.append((_angle(ny, nx), angle_b))
    return out


@dataclass(frozen=True)
class _Fixed:
    """What a domain's graph holds whatever the start: each disc's node angles (its leftmost and
    rightmost points, goal-line crossings and common tangents with the other discs) with their
    points (None where a point lies outside the bounds or inside another disc), the straight
    edges between those points and their climbs to the goal line, and each disc's forbidden
    arcs. Made once per domain (`_fixed`), so that a query decides only its own start's edges:
    the ladder and the scripted teacher ask for thousands of starts in one domain."""

    angles: tuple[frozenset[float], ...]
    points: dict[tuple[int, float], tuple[float, float] | None]
    index: dict[tuple[int, float], int]  # of the points kept, into segment and climb
    segment: list[list[float | None]]  # [a][b]: the cost from a to b, None where blocked
    climb: list[float | None]
    forbidden: tuple[list[tuple[float, float]], ...]


def _point_on(domain: Domain, i: int, t: float) -> tuple[float, float] | None:
    cx, cy, rho = domain.discs[i]
    x, y = cx + rho * math.cos(t), cy + rho * math.sin(t)
    inside_other = any(
        math.hypot(x - ox, y - oy) < orho - domain.eps
        for j, (ox, oy, orho) in enumerate(domain.discs)
        if j != i
    )
    return (x, y) if _inside_bounds(domain, x, y) and not inside_other else None


def _segment_cost(domain: Domain, a: tuple[float, float], b: tuple[float, float]) -> float | None:
    if not _segment_clear(domain, a[0], a[1], b[0], b[1]):
        return None
    return math.hypot(b[0] - a[0], b[1] - a[1])


def _climb_cost(domain: Domain, a: tuple[float, float]) -> float | None:
    climb = domain.goal_y - a[1]
    if climb <= domain.eps:
        return 0.0
    return climb if _segment_clear(domain, a[0], a[1], a[0], domain.goal_y) else None


@functools.lru_cache(maxsize=64)
def _fixed(domain: Domain) -> _Fixed:
    angles: list[set[float]] = [set() for _ in domain.discs]
    for i, disc in enumerate(domain.discs):
        angles[i] |= {0.0, math.pi}  # where a path can leave straight up (or arrive)
        cx, cy, rho = disc
        k = (domain.goal_y - cy) / rho
        if -1.0 <= k <= 1.0:  # crosses the goal line
            s = math.asin(k)
            angles[i] |= {s % TWO_PI, (math.pi - s) % TWO_PI}
        for j in range(i + 1, len(domain.discs)):
            for ta, tb in _common_tangents(disc, domain.discs[j]):
                angles[i].add(ta)
                angles[j].add(tb)
    points = {(i, t): _point_on(domain, i, t) for i in range(len(domain.discs)) for t in angles[i]}
    kept = [(key, p) for key, p in points.items() if p is not None]
    index = {key: k for k, (key, _) in enumerate(kept)}
    segment = [[_segment_cost(domain, pa, pb) if pa is not pb else None for _, pb in kept]
               for _, pa in kept]  # fmt: skip
    climb = [_climb_cost(domain, p) for _, p in kept]
    forbidden = tuple(_forbidden_arcs(domain, i) for i in range(len(domain.discs)))
    return _Fixed(tuple(frozenset(a) for a in angles), points, index, segment, climb, forbidden)


def _nodes(domain: Domain, start: tuple[float, float], fixed: _Fixed) -> list[_Node]:
    nodes = [_Node(start[0], start[1], -1, 0.0)]
    for i, disc in enumerate(domain.discs):
        for t in sorted(fixed.angles[i].union(_circle_point_tangents(disc, *start))):
            point = fixed.points[(i, t)] if t in fixed.angles[i] else _point_on(domain, i, t)
            if point is not None:
                nodes.append(_Node(point[0], point[1], i, t))
    return nodes


def shortest_path(domain: Domain, start: tuple[float, float]) -> Path:
    """The shortest path of the centre from `start` to the line y = goal_y."""
    if start[1] >= domain.goal_y:
        return Path(0.0, (start,))
    fixed = _fixed(domain)
    nodes = _nodes(domain, start, fixed)
    keys = [fixed.index.get((p.disc, p.angle)) for p in nodes]  # None: this start's own
    n = len(nodes)
    edges: list[list[tuple[int, float, int]]] = [[] for _ in range(n + 1)]  # (to, cost, arc)
    goal = n  # a virtual node: the goal line
    for a in range(n):
        pa = nodes[a]
        for b in range(a + 1, n):
            pb = nodes[b]
            if keys[a] is not None and keys[b] is not None:
                cost = fixed.segment[keys[a]][keys[b]]
            else:
                cost = _segment_cost(domain, (pa.x, pa.y), (pb.x, pb.y))
            if cost is not None:
                edges[a].append((b, cost, 0))
                edges[b].append((a, cost, 0))
        climb = fixed.climb[keys[a]] if keys[a] is not None else _climb_cost(domain, (pa.x, pa.y))
        if climb is not None:
            edges[a].append((goal, climb, 0))
    for i, (_, _, rho) in enumerate(domain.discs):
        on_disc = sorted((nodes[k].angle, k) for k in range(n) if nodes[k].disc == i)
        forbidden = fixed.forbidden[i]
        for m, (t0, k0) in enumerate(on_disc):
            t1, k1 = on_disc[(m + 1) % len(on_disc)]
            sweep = (t1 - t0) % TWO_PI
            if len(on_disc) < 2 or sweep == 0.0:
                continue
            middle, half = t0 + sweep / 2.0, sweep / 2.0
            # An open forbidden arc meets this arc unless they at most touch at an end.
            blocked = any(_angular_distance(middle, c) < half + w - TOL * 10 for c, w in forbidden)
            if not blocked:
                edges[k0].append((k1, rho * sweep, 1))  # counterclockwise from k0
                edges[k1].append((k0, rho * sweep, -1))
    distance = [math.inf] * (n + 1)
    previous: list[tuple[int, int] | None] = [None] * (n + 1)
    distance[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        dist, a = heapq.heappop(heap)
        if dist > distance[a] or a == goal:
            continue
        for b, cost, arc in edges[a]:
            if dist + cost < distance[b]:
                distance[b] = dist + cost
                previous[b] = (a, arc)
                heapq.heappush(heap, (dist + cost, b))
    if not math.isfinite(distance[goal]):
        return Path(math.inf, ())
    return Path(distance[goal], _polyline(domain, nodes, previous, goal))


def _polyline(domain: Domain, nodes, previous, goal) -> tuple[tuple[float, float], ...]:
    chain = []
    k = goal
    while previous[k] is not None:
        a, arc = previous[k]
        chain.append((a, k, arc))
        k = a
    chain.reverse()
    points = [(nodes[0].x, nodes[0].y)]
    for a, b, arc in chain:
        if b == goal:
            points.append((nodes[a].x, domain.goal_y))
        elif arc == 0:
            points.append((nodes[b].x, nodes[b].y))
        else:
            cx, cy, rho = domain.discs[nodes[a].disc]
            sweep = ((nodes[b].angle - nodes[a].angle) * arc) % TWO_PI
            steps = max(2, math.ceil(math.degrees(sweep) / 2.0))
            for s in range(1, steps + 1):
                t = nodes[a].angle + arc * sweep * s / steps
                points.append((cx + rho * math.cos(t), cy + rho * math.sin(t)))
    return tuple(points)
