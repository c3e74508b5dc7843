"""A* (eq. 1) against a brute-force Dijkstra, and the line-of-sight smoothing."""

import heapq
import math

import numpy as np
import pytest

from sonarnav.services.planner.astar import (DIAGONAL_COST, NEIGHBOURS_8, STRAIGHT_COST, UNITS_PER_PX, _line_free,
                                             astar, astar_reference, smooth_path)


def dijkstra(free, start, goal):
    """Plain Dijkstra over the paper's 8-neighbour moves: the oracle."""
    return dijkstra_moves(free, start, goal, NEIGHBOURS_8, UNITS_PER_PX)


def path_cost(path):
    steps = np.abs(np.diff(path, axis=0))
    assert np.all(steps.max(axis=1) == 1), "a path moves one cell at a time"
    return float(sum(DIAGONAL_COST if a and b else STRAIGHT_COST for a, b in steps))


@pytest.mark.parametrize("seed", range(40))
def test_optimal_on_random_grids(seed):
    rng = np.random.default_rng(seed)
    rows, cols = rng.integers(5, 30, 2)
    free = (rng.random((rows, cols)) > rng.uniform(0.1, 0.45)).astype(np.uint8)
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    goal = (int(rng.integers(rows)), int(rng.integers(cols)))
    free[start] = free[goal] = 1
    want = dijkstra(free, start, goal)
    got = astar(free, start, goal)
    ref = astar_reference(free, start, goal)
    if math.isinf(want):
        assert not got.found and not ref.found and math.isinf(got.cost_px)
        return
    assert got.cost_px == pytest.approx(want, abs=1e-9)
    assert ref.cost_px == pytest.approx(want, abs=1e-9)
    path = got.path_rc
    assert tuple(path[0]) == start and tuple(path[-1]) == goal
    assert all(free[r, c] for r, c in path)
    assert path_cost(path) == pytest.approx(want, abs=1e-9)


def test_empty_grid_cost_is_octile():
    got = astar(np.ones((50, 80), np.uint8), (49, 0), (0, 79))
    assert got.cost_px == pytest.approx(1.4 * 49 + 1.0 * 30)
    assert got.expanded <= 80 + 5  # the heuristic is exact here: almost no detours explored


def test_outside_the_grid_is_an_error():
    with pytest.raises(ValueError, match="outside"):
        astar(np.ones((5, 5), np.uint8), (0, 0), (5, 0))


def test_smoothing_keeps_the_path_free_and_shortens_it():
    free = np.ones((60, 60), np.uint8)
    free[20:40, 25:35] = 0
    res = astar(free, (59, 30), (0, 30))
    corners = smooth_path(free, res.path_rc)
    assert tuple(corners[0]) == (59, 30) and tuple(corners[-1]) == (0, 30)
    for a, b in zip(corners[:-1], corners[1:]):
        assert _line_free(free, a[0], a[1], b[0], b[1])
    smooth_len = float(np.hypot(*np.diff(corners, axis=0).T).sum())
    assert smooth_len < res.cost_px
    # the true shortest path around the block: via its two near corners
    true = 2 * math.hypot(5.5, 19.5) + 20  # roughly; the smoothed one is within 3 % of it
    assert smooth_len == pytest.approx(true, rel=0.03)


def dijkstra_moves(free, start, goal, moves, units_per_px):
    rows, cols = free.shape
    dist = {start: 0}
    heap = [(0, start)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        if u == goal:
            return d / units_per_px
        for dr, dc, k in moves:
            v = (u[0] + dr, u[1] + dc)
            if not (0 <= v[0] < rows and 0 <= v[1] < cols and free[v]):
                continue
            if max(abs(dr), abs(dc)) > 1 and not _line_free(np.pad(free, 2), u[0] + 2, u[1] + 2, v[0] + 2, v[1] + 2):
                continue
            if d + k < dist.get(v, math.inf):
                dist[v] = d + k
                heapq.heappush(heap, (d + k, v))
    return math.inf


@pytest.mark.parametrize("neighbours", [16, 24])
@pytest.mark.parametrize("seed", range(15))
def test_five_by_five_neighbourhoods_are_optimal_too(neighbours, seed):
    from sonarnav.services.planner.astar import NEIGHBOURHOODS

    rng = np.random.default_rng(100 + seed)
    rows, cols = rng.integers(6, 25, 2)
    free = (rng.random((rows, cols)) > rng.uniform(0.1, 0.35)).astype(np.uint8)
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    goal = (int(rng.integers(rows)), int(rng.integers(cols)))
    free[start] = free[goal] = 1
    nb = NEIGHBOURHOODS[neighbours]
    want = dijkstra_moves(free, start, goal, nb.moves, nb.units_per_px)
    got = astar(free, start, goal, neighbours=neighbours)
    if math.isinf(want):
        assert not got.found
    else:
        assert got.cost_px == pytest.approx(want, abs=1e-9)


def test_eight_geometry_is_shorter_on_open_water():
    free = np.ones((200, 200), np.uint8)
    four = astar(free, (199, 0), (0, 99))
    eight = astar(free, (199, 0), (0, 99), neighbours=16)
    true = math.hypot(199, 99)
    assert four.cost_px > eight.cost_px > true * 0.995
    assert eight.cost_px / true < 1.01 < four.cost_px / true
