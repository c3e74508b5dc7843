"""A* on an occupancy grid (paper eq. 1, F = G + H), compiled with numba.

Step costs are the paper's: 1.0 for a horizontal or vertical move, 1.4 for a diagonal
(the "4-geometry", 8 neighbours at 45 degrees). The heuristic is the octile distance with
those same costs, which is exact on an empty grid and so admissible and consistent. Costs
are held as integers (units of 0.2 px), so the search is exact and needs no float
tie-break tricks; the open list is a bucket queue.

`astar_reference` is the same search in plain Python with heapq: the benchmark's
reference and the tests' cross-check.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

# Costs in integer units of 0.2 px, so that every G, H and F is exact: 1.0 px = 5, 1.4 px = 7.
UNITS_PER_PX = 5
STRAIGHT_UNITS = 5
DIAGONAL_UNITS = 7
STRAIGHT_COST = STRAIGHT_UNITS / UNITS_PER_PX
DIAGONAL_COST = DIAGONAL_UNITS / UNITS_PER_PX
NEIGHBOURS_8 = (  # (d_row, d_col, units)
    (-1, 0, STRAIGHT_UNITS), (1, 0, STRAIGHT_UNITS), (0, -1, STRAIGHT_UNITS), (0, 1, STRAIGHT_UNITS),
    (-1, -1, DIAGONAL_UNITS), (-1, 1, DIAGONAL_UNITS), (1, -1, DIAGONAL_UNITS), (1, 1, DIAGONAL_UNITS),
)


@dataclass(frozen=True)
class SearchResult:
    path_rc: np.ndarray  # (N, 2) int32, start first; empty when not found
    cost_px: float  # G(goal) in pixels; inf when not found
    expanded: int
    complete: bool = True  # False: stopped at its expansion budget, neither found nor shown unreachable

    @property
    def found(self) -> bool:
        return len(self.path_rc) > 0


@njit(cache=True)
def _astar(padded, sr, sc, gr, gc, d_row, d_col, units, long_move, max_units, octile, kappa,
           g, parent, mark, gen, max_expanded, entry_cell, entry_next):
    """A* with a bucket queue (Dial): with integer costs and a consistent heuristic, F of a
    new entry lies within [F, F + 2 * max_units] of the entry being expanded, so a ring of
    2 * max_units + 1 LIFO buckets orders the open list in O(1). `padded` has a border of
    blocked cells (two wide), so neighbours need no bounds checks. A move longer than one
    cell also needs the cells it passes free.

    `g`, `parent` and `mark` are a workspace kept between searches: a cell's G and parent hold
    for this search only where `mark` is 2 gen (reached) or 2 gen + 1 (closed), so nothing is
    cleared: a search costs what it expands, not the grid's size; so are the open list's
    entries, `entry_cell` and `entry_next`, returned (grown, if they grew). It gives up
    (expanded -1) after `max_expanded` expansions."""
    rows, cols = padded.shape
    free = padded.ravel()
    n_nb = d_row.shape[0]
    offsets = d_row * cols + d_col
    big = np.iinfo(np.int32).max
    reached = 2 * gen
    done = reached + 1
    n_buckets = 2 * max_units + 1
    head = np.full(n_buckets, -1, dtype=np.int32)
    sr, sc, gr, gc = sr + PAD, sc + PAD, gr + PAD, gc + PAD
    start, goal = _begin(sr * cols + sc, gr * cols + gc, g, mark, reached, entry_cell, entry_next)
    f = _heuristic(sr, sc, gr, gc, octile, kappa)
    head[f % n_buckets] = 0
    used = 1
    pending = 1
    expanded = 0
    found = False
    while pending > 0:
        b = f % n_buckets
        k = head[b]
        if k < 0:
            f += 1
            continue
        head[b] = entry_next[k]
        pending -= 1
        u = entry_cell[k]
        if mark[u] == done:
            continue  # a stale entry: u was reached more cheaply since
        if expanded == max_expanded:
            return np.empty((0, 2), dtype=np.int32), -1, -1, entry_cell, entry_next
        mark[u] = done
        expanded += 1
        if u == goal:
            found = True
            break
        gu = g[u]
        ur = u // cols
        uc = u - ur * cols
        for i in range(n_nb):
            v = u + offsets[i]
            if free[v] == 0:
                continue
            mv = mark[v]
            if mv == done:
                continue
            if long_move[i] and not _line_free(padded, ur, uc, ur + d_row[i], uc + d_col[i]):
                continue
            ng = gu + units[i]
            if ng < (g[v] if mv == reached else big):
                g[v] = ng
                mark[v] = reached
                parent[v] = u
                if used == entry_cell.shape[0]:
                    entry_cell, entry_next = _grown(entry_cell, entry_next, used)
                vr = v // cols
                fv = ng + _heuristic(vr, v - vr * cols, gr, gc, octile, kappa)
                bb = fv % n_buckets
                entry_cell[used] = v
                entry_next[used] = head[bb]
                head[bb] = used
                used += 1
                pending += 1
    if not found:
        return np.empty((0, 2), dtype=np.int32), -1, expanded, entry_cell, entry_next
    return _path_to(parent, start, goal, cols), g[goal], expanded, entry_cell, entry_next


@njit(cache=True, inline="always")
def _heuristic(r, c, gr, gc, octile, kappa):
    dr = abs(r - gr)
    dc = abs(c - gc)
    if octile:
        lo = min(dr, dc)
        return STRAIGHT_UNITS * (max(dr, dc) - lo) + DIAGONAL_UNITS * lo
    return int(kappa * math.sqrt(dr * dr + dc * dc))


PAD = 2  # blocked border: the longest move is two cells


@njit(cache=True, inline="always")
def _begin(start, goal, g, mark, reached, entry_cell, entry_next):
    """A search's first entry, the start, reached at no cost."""
    g[start] = 0
    mark[start] = reached
    entry_cell[0] = start
    entry_next[0] = -1
    return start, goal


@njit(cache=True, inline="always")
def _move_8(i):
    """NEIGHBOURS_8's move i, in its order, and its cost: written out, constants to the compiler."""
    if i == 0:
        return -1, 0, STRAIGHT_UNITS
    if i == 1:
        return 1, 0, STRAIGHT_UNITS
    if i == 2:
        return 0, -1, STRAIGHT_UNITS
    if i == 3:
        return 0, 1, STRAIGHT_UNITS
    if i == 4:
        return -1, -1, DIAGONAL_UNITS
    if i == 5:
        return -1, 1, DIAGONAL_UNITS
    if i == 6:
        return 1, -1, DIAGONAL_UNITS
    return 1, 1, DIAGONAL_UNITS


@njit(cache=True)
def _astar_8(padded, sr, sc, gr, gc, g, parent, mark, gen, max_expanded, entry_cell, entry_next):
    """`_astar` for the paper's 8 neighbours, its moves and costs written out so that the
    compiler holds them as constants (a third faster). The same moves in the same order, so
    the same search: every path, G and expansion count is `_astar`'s (tests/test_astar.py)."""
    rows, cols = padded.shape
    free = padded.ravel()
    big = np.iinfo(np.int32).max
    reached = 2 * gen
    done = reached + 1
    n_buckets = 2 * DIAGONAL_UNITS + 1
    head = np.full(n_buckets, -1, dtype=np.int32)
    sr, sc, gr, gc = sr + PAD, sc + PAD, gr + PAD, gc + PAD
    start, goal = _begin(sr * cols + sc, gr * cols + gc, g, mark, reached, entry_cell, entry_next)
    f = _heuristic(sr, sc, gr, gc, True, 0.0)
    b = f % n_buckets
    head[b] = 0
    used = 1
    pending = 1
    expanded = 0
    found = False
    while pending > 0:
        k = head[b]
        if k < 0:
            f += 1
            b += 1
            if b == n_buckets:
                b = 0
            continue
        head[b] = entry_next[k]
        pending -= 1
        u = entry_cell[k]
        if mark[u] == done:
            continue  # a stale entry: u was reached more cheaply since
        if expanded == max_expanded:
            return np.empty((0, 2), dtype=np.int32), -1, -1, entry_cell, entry_next
        mark[u] = done
        expanded += 1
        if u == goal:
            found = True
            break
        gu = g[u]
        ur = u // cols
        uc = u - ur * cols
        if used + 8 > entry_cell.shape[0]:
            entry_cell, entry_next = _grown(entry_cell, entry_next, used)
        for i in range(8):
            dr, dc, w = _move_8(i)
            v = u + dr * cols + dc
            if free[v] == 0:
                continue
            mv = mark[v]
            if mv == done:
                continue
            ng = gu + w
            if ng < (g[v] if mv == reached else big):
                g[v] = ng
                mark[v] = reached
                parent[v] = u
                fv = ng + _heuristic(ur + dr, uc + dc, gr, gc, True, 0.0)
                bb = b + (fv - f)  # fv % n_buckets, as fv lies in [f, f + 2 * DIAGONAL_UNITS]
                if bb >= n_buckets:
                    bb -= n_buckets
                entry_cell[used] = v
                entry_next[used] = head[bb]
                head[bb] = used
                used += 1
                pending += 1
    if not found:
        return np.empty((0, 2), dtype=np.int32), -1, expanded, entry_cell, entry_next
    return _path_to(parent, start, goal, cols), g[goal], expanded, entry_cell, entry_next


@njit(cache=True)
def _grown(entry_cell, entry_next, used):
    """The open list's entries in arrays twice as long, the first `used` kept."""
    cell = np.empty(2 * entry_cell.shape[0], dtype=np.int32)
    cell[:used] = entry_cell[:used]
    nxt = np.empty(2 * entry_next.shape[0], dtype=np.int32)
    nxt[:used] = entry_next[:used]
    return cell, nxt


@njit(cache=True)
def _path_to(parent, start, goal, cols):
    """The path from `start` to `goal` along `parent`, in cells of the unpadded grid."""
    length = 1
    v = goal
    while v != start:
        v = parent[v]
        length += 1
    path = np.empty((length, 2), dtype=np.int32)
    v = goal
    for k in range(length - 1, -1, -1):
        path[k, 0] = v // cols - PAD
        path[k, 1] = v % cols - PAD
        v = parent[v]
    return path


@dataclass(frozen=True)
class Neighbourhood:
    """Moves of the search: (d_row, d_col, cost in units), `units_per_px` units a pixel.
    `octile`: the heuristic is the octile distance with the straight/diagonal costs (exact
    for 8 neighbours); otherwise kappa * Euclidean distance with kappa the lowest cost per
    pixel of any move, which is admissible and consistent for any move set."""

    name: str
    moves: tuple[tuple[int, int, int], ...]
    units_per_px: int
    octile: bool

    def arrays(self):
        d_row = np.array([m[0] for m in self.moves], dtype=np.int64)
        d_col = np.array([m[1] for m in self.moves], dtype=np.int64)
        units = np.array([m[2] for m in self.moves], dtype=np.int64)
        long = np.array([max(abs(m[0]), abs(m[1])) > 1 for m in self.moves], dtype=np.bool_)
        kappa = min(m[2] / math.hypot(m[0], m[1]) for m in self.moves) * (1 - 1e-9)
        return d_row, d_col, units, long, kappa


def _five_by_five(with_double_steps: bool) -> tuple[tuple[int, int, int], ...]:
    # the paper's "8-geometry" (its ref. 16): the 5×5 neighbourhood, costs in 0.01 px,
    # 1.0 and 1.4 as in the 4-geometry, sqrt(5) for the knight's moves
    moves = [(sr * a, sc * b, 224) for sr in (-1, 1) for sc in (-1, 1) for a, b in ((1, 2), (2, 1))]
    moves += [(r, c, m * 20) for r, c, m in NEIGHBOURS_8]
    if with_double_steps:
        moves += [(2 * r, 2 * c, 2 * m * 20) for r, c, m in NEIGHBOURS_8]
    return tuple(moves)


NEIGHBOURHOODS = {
    8: Neighbourhood("4-geometry (8 neighbours, 45 degree steps)", NEIGHBOURS_8, UNITS_PER_PX, True),
    16: Neighbourhood("8-geometry, 16 distinct directions of the 5×5 neighbourhood", _five_by_five(False), 100, False),
    24: Neighbourhood("8-geometry, all 24 neighbours of the 5×5 neighbourhood", _five_by_five(True), 100, False),
}
_ARRAYS = {k: n.arrays() for k, n in NEIGHBOURHOODS.items()}


def astar(free: np.ndarray, start_rc: tuple[int, int], goal_rc: tuple[int, int],
          neighbours: int = 8, max_expanded: int | None = None) -> SearchResult:
    """Shortest path over cells where `free` is non-zero; `neighbours` is 8 (the paper's
    4-geometry), 16 or 24 (its 8-geometry). With `max_expanded`, a search that has not ended
    after that many expansions stops there (`complete` false); one that ends within it is
    the same search as without it."""
    _check_cells(free, start_rc, goal_rc)
    if neighbours not in NEIGHBOURHOODS:
        raise ValueError(f"neighbours must be one of {sorted(NEIGHBOURHOODS)}, not {neighbours}")
    nb = NEIGHBOURHOODS[neighbours]
    d_row, d_col, units, long, kappa = _ARRAYS[neighbours]
    work = _workspace(free.shape)
    inner = work.padded[PAD:-PAD, PAD:-PAD]
    if free.dtype == np.uint8:
        inner[...] = free  # (what is not 0 is free, whatever its value)
    else:
        inner[...] = free != 0
    work.gen += 1
    cells = int(start_rc[0]), int(start_rc[1]), int(goal_rc[0]), int(goal_rc[1])
    budget = -1 if max_expanded is None else int(max_expanded)
    if neighbours == 8:
        path, g, expanded, work.entry_cell, work.entry_next = _astar_8(
            work.padded, *cells, work.g, work.parent, work.mark, work.gen, budget, work.entry_cell, work.entry_next)
    else:
        path, g, expanded, work.entry_cell, work.entry_next = _astar(
            work.padded, *cells, d_row, d_col, units, long, int(units.max()), nb.octile, kappa,
            work.g, work.parent, work.mark, work.gen, budget, work.entry_cell, work.entry_next)
    if expanded < 0:
        return SearchResult(path, math.inf, int(max_expanded), complete=False)
    cost = g / nb.units_per_px if g >= 0 else math.inf
    return SearchResult(path, cost, int(expanded))


class _Workspace:
    """The search's arrays for one grid size, allocated once (see `_astar`, `_astar_8`)."""

    def __init__(self, shape: tuple[int, int]):
        rows, cols = shape[0] + 2 * PAD, shape[1] + 2 * PAD
        self.padded = np.zeros((rows, cols), np.uint8)  # the border stays blocked
        self.g = np.zeros(rows * cols, np.int32)
        self.parent = np.zeros(rows * cols, np.int32)
        self.mark = np.zeros(rows * cols, np.int32)
        self.gen = 0
        self.entry_cell = np.empty(1 << 16, np.int32)  # the open list's entries
        self.entry_next = np.empty(1 << 16, np.int32)


_WORKSPACES: dict[tuple[int, int], _Workspace] = {}


def _workspace(shape: tuple[int, int]) -> _Workspace:
    work = _WORKSPACES.get(shape)
    if work is None or 2 * work.gen + 3 >= np.iinfo(np.int32).max:
        work = _WORKSPACES[shape] = _Workspace(shape)
    return work


def warm_up() -> None:
    """Compile (or load the cached compilation) before the first real plan."""
    astar(np.ones((4, 4), np.uint8), (0, 0), (3, 3))
    astar(np.ones((4, 4), np.uint8), (0, 0), (3, 3), neighbours=16)


def _check_cells(free: np.ndarray, start_rc, goal_rc) -> None:
    rows, cols = free.shape
    for name, (r, c) in (("start", start_rc), ("goal", goal_rc)):
        if not (0 <= r < rows and 0 <= c < cols):
            raise ValueError(f"{name} cell {(r, c)} is outside the {rows}×{cols} grid")


def astar_reference(free: np.ndarray, start_rc: tuple[int, int], goal_rc: tuple[int, int]) -> SearchResult:
    """The same search in plain Python with heapq (benchmark reference, test oracle)."""
    _check_cells(free, start_rc, goal_rc)
    rows, cols = free.shape
    free_list = free.astype(bool).tolist()
    gr, gc = goal_rc

    def h(r, c):
        dr, dc = abs(r - gr), abs(c - gc)
        lo = min(dr, dc)
        return STRAIGHT_UNITS * (max(dr, dc) - lo) + DIAGONAL_UNITS * lo

    g = {tuple(start_rc): 0}
    parent = {}
    closed = set()
    heap = [(h(*start_rc), h(*start_rc), tuple(start_rc))]
    expanded = 0
    goal = tuple(goal_rc)
    while heap:
        _, _, u = heapq.heappop(heap)
        if u in closed:
            continue
        closed.add(u)
        expanded += 1
        if u == goal:
            path = [u]
            while u in parent:
                u = parent[u]
                path.append(u)
            return SearchResult(np.array(path[::-1], dtype=np.int32), g[goal] / UNITS_PER_PX, expanded)
        ur, uc = u
        gu = g[u]
        for dr, dc, k in NEIGHBOURS_8:
            vr, vc = ur + dr, uc + dc
            if 0 <= vr < rows and 0 <= vc < cols and free_list[vr][vc]:
                v = (vr, vc)
                if v in closed:
                    continue
                ng = gu + k
                if ng < g.get(v, math.inf):
                    g[v] = ng
                    parent[v] = u
                    hv = h(vr, vc)
                    heapq.heappush(heap, (ng + hv, hv, v))
    return SearchResult(np.empty((0, 2), dtype=np.int32), math.inf, expanded)


@njit(cache=True)
def _line_free(free, r0, c0, r1, c1):
    """True when every cell the segment between two cell centres passes is free (sampled
    every quarter cell, so corners are not cut)."""
    n = int(max(abs(r1 - r0), abs(c1 - c0)) * 4) + 1
    for k in range(n + 1):
        t = k / n
        r = int(np.floor(r0 + (r1 - r0) * t + 0.5))
        c = int(np.floor(c0 + (c1 - c0) * t + 0.5))
        if free[r, c] == 0:
            return False
    return True


SMOOTH_BLOCK = 8  # cells a side of the blocks `_smooth` knows wholly free


@njit(cache=True, inline="always")
def _sample(r0, c0, r1, c1, k, n):
    """The cell of `_line_free`'s k-th of n samples."""
    t = k / n
    return int(np.floor(r0 + (r1 - r0) * t + 0.5)), int(np.floor(c0 + (c1 - c0) * t + 0.5))


@njit(cache=True)
def _line_free_blocks(free, blocks, r0, c0, r1, c1):
    """`_line_free`, the same samples, skipping those inside a block wholly free. A sample's
    row and column are each monotone in k, so the samples in one block are consecutive:
    from one inside a free block, galloping then bisecting finds the last."""
    n = int(max(abs(r1 - r0), abs(c1 - c0)) * 4) + 1
    k = 0
    while k <= n:
        r, c = _sample(r0, c0, r1, c1, k, n)
        if free[r, c] == 0:
            return False
        br, bc = r // SMOOTH_BLOCK, c // SMOOTH_BLOCK
        if blocks[br, bc] == 0:  # not looked at yet: wholly free (1) or not (2)
            blocks[br, bc] = 1 if free[br * SMOOTH_BLOCK:(br + 1) * SMOOTH_BLOCK,
                                       bc * SMOOTH_BLOCK:(bc + 1) * SMOOTH_BLOCK].all() else 2
        if blocks[br, bc] != 1:
            k += 1
            continue
        inside, step = k, 1  # the last sample known in the block; then one known past it
        while True:
            j = inside + step
            if j > n:
                outside = n + 1
                break
            rj, cj = _sample(r0, c0, r1, c1, j, n)
            if rj // SMOOTH_BLOCK != br or cj // SMOOTH_BLOCK != bc:
                outside = j
                break
            inside, step = j, step * 2
        while outside - inside > 1:
            j = (inside + outside) // 2
            rj, cj = _sample(r0, c0, r1, c1, j, n)
            if rj // SMOOTH_BLOCK == br and cj // SMOOTH_BLOCK == bc:
                inside = j
            else:
                outside = j
        k = outside
    return True


@njit(cache=True)
def _smooth(free, path):
    n = path.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    blocks = np.zeros(((free.shape[0] + SMOOTH_BLOCK - 1) // SMOOTH_BLOCK,
                       (free.shape[1] + SMOOTH_BLOCK - 1) // SMOOTH_BLOCK), dtype=np.uint8)
    anchor = 0
    j = 1
    while j < n - 1:
        if _line_free_blocks(free, blocks, path[anchor, 0], path[anchor, 1], path[j + 1, 0], path[j + 1, 1]):
            j += 1
        else:
            keep[j] = True
            anchor = j
            j += 1
    return path[keep]


def smooth_path(free: np.ndarray, path_rc: np.ndarray) -> np.ndarray:
    """Line-of-sight shortening of a grid path (greedy string pulling): the corners of the
    8-neighbour path that free straight lines can skip are dropped, which brings it within
    a fraction of a per cent of the true any-angle shortest path."""
    if len(path_rc) < 3:
        return path_rc
    return _smooth(np.ascontiguousarray(free, dtype=np.uint8), np.ascontiguousarray(path_rc, dtype=np.int32))
