"""A* (eq. 1) against a brute-force Dijkstra, and the line-of-sight smoothing."""

import heapq
import math

import numpy as np
import pytest

from sonarnav.services.planner.astar import (DIAGONAL_COST, NEIGHBOURS_8, SMOOTH_BLOCK, STRAIGHT_COST, UNITS_PER_PX,
                                             _line_free, _line_free_blocks, astar, astar_reference, smooth_path)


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


def _generic_search(free, start, goal):
    """The search of the generic kernel (any neighbourhood) with the 8 neighbours."""
    from sonarnav.services.planner import astar as A

    work = A._Workspace(free.shape)
    work.padded[A.PAD:-A.PAD, A.PAD:-A.PAD] = free != 0
    d_row, d_col, units, long, kappa = A._ARRAYS[8]
    return A._astar(work.padded, *start, *goal, d_row, d_col, units, long, int(units.max()), True, kappa,
                    work.g, work.parent, work.mark, 1, -1, work.entry_cell, work.entry_next)[:3]


@pytest.mark.parametrize("seed", range(4))
def test_the_eight_neighbour_kernel_is_the_generic_search(seed):
    """Every path, G and expansion count the same, on speckled grids and on blob fields of
    the sonar view's size."""
    rng = np.random.default_rng(seed)
    for k in range(30):
        if k % 3:
            shape = (int(rng.integers(5, 120)), int(rng.integers(5, 160)))
            free = (rng.random(shape) > rng.uniform(0.05, 0.45)).astype(np.uint8)
        else:
            shape = (500, 866)
            free = _blobs(rng, shape, 12, 0.0)
        cells = np.argwhere(free > 0)
        if not len(cells):
            continue
        start, goal = (tuple(int(x) for x in cells[rng.integers(len(cells))]) for _ in range(2))
        got = astar(free, start, goal)
        path, g, expanded = _generic_search(free, start, goal)
        assert np.array_equal(got.path_rc, path) and got.expanded == expanded
        assert got.cost_px == (g / UNITS_PER_PX if g >= 0 else math.inf)


@pytest.mark.parametrize("neighbours", [8, 16])
def test_the_open_list_grows_as_a_search_needs(neighbours):
    """A workspace whose open list starts at 16 entries gives the same search as a roomy one."""
    from sonarnav.services.planner import astar as A

    free = np.ones((200, 300), np.uint8)
    free[20:180, 150] = 0
    roomy = astar(free, (100, 0), (100, 299), neighbours)
    work = A._workspace(free.shape)
    work.entry_cell, work.entry_next = np.empty(16, np.int32), np.empty(16, np.int32)
    grown = astar(free, (100, 0), (100, 299), neighbours)
    assert len(work.entry_cell) > 1000
    assert np.array_equal(grown.path_rc, roomy.path_rc) and grown.expanded == roomy.expanded


def _blobs(rng, shape, n, speckle):
    import cv2

    free = np.ones(shape, np.uint8)
    for r, c, radius in zip(rng.integers(0, shape[0], n), rng.integers(0, shape[1], n), rng.integers(1, 40, n)):
        cv2.circle(free, (int(c), int(r)), int(radius), 0, -1)
    free[rng.random(shape) < speckle] = 0
    return free


def test_line_check_skipping_free_blocks_is_the_sampled_check():
    """Lines between random free cells of grids with blobs and speckle, the blocks' states
    carried from line to line as smoothing carries them: the same answer every time."""
    rng = np.random.default_rng(3)
    for _ in range(60):
        shape = (int(rng.integers(20, 200)), int(rng.integers(20, 300)))
        free = _blobs(rng, shape, int(rng.integers(0, 20)), float(rng.choice([0.0, 0.002, 0.05])))
        blocks = np.zeros((-(-shape[0] // SMOOTH_BLOCK), -(-shape[1] // SMOOTH_BLOCK)), np.uint8)
        cells = np.argwhere(free > 0)
        if not len(cells):
            continue
        ends = cells[rng.integers(len(cells), size=(40, 2))]
        for (r0, c0), (r1, c1) in ends:
            assert _line_free_blocks(free, blocks, r0, c0, r1, c1) == _line_free(free, r0, c0, r1, c1)


def test_a_search_stops_at_its_budget_and_within_it_is_the_same_search():
    free = np.ones((200, 300), np.uint8)
    free[50:150, 100:110] = 0
    whole = astar(free, (100, 0), (100, 299))
    assert whole.found and whole.complete
    within = astar(free, (100, 0), (100, 299), max_expanded=whole.expanded)
    assert within.complete and np.array_equal(within.path_rc, whole.path_rc) and within.expanded == whole.expanded
    short = astar(free, (100, 0), (100, 299), max_expanded=whole.expanded - 1)
    assert not short.found and not short.complete and short.expanded == whole.expanded - 1
    free[:, 150] = 0  # walled off: the search ends, unfound, within a budget bigger than the half it searches
    walled = astar(free, (100, 0), (100, 299), max_expanded=200 * 150)
    assert not walled.found and walled.complete and walled.expanded == 200 * 150 - 100 * 10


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
