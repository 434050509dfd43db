"""The forest's queries against brute force on a random forest."""

from __future__ import annotations

import numpy as np

from demo_planner_ros.planning.forest import Forest


def _random_forest(rng: np.random.Generator, nodes: int, trees: int) -> Forest:
    forest = Forest(nq=3, num_states=2)
    ids = [forest.new_tree() for _ in range(trees)]
    for _ in range(nodes):
        forest.add_node(rng.uniform(-1, 1, 3), int(rng.integers(2)), ids[int(rng.integers(trees))])
    # Merge a few trees through edges, as linking does.
    for _ in range(trees // 4):
        a, b = rng.integers(nodes, size=2)
        forest.connect(int(a), int(b))
    return forest


def _brute_force(forest: Forest, state: int, q: np.ndarray, exclude_root: int) -> list[int]:
    best: dict[int, tuple[float, int]] = {}
    for node in range(forest.num_nodes):
        root = forest.root(node)
        if forest.state[node] != state or root == exclude_root:
            continue
        d = float(np.sum((forest.q[node] - q) ** 2))
        if root not in best or d < best[root][0]:
            best[root] = (d, node)
    return [node for _, node in sorted(best.values())]


def test_nearest_per_tree_matches_brute_force_with_and_without_limit():
    rng = np.random.default_rng(0)
    for nodes, trees in ((40, 5), (2000, 300), (2000, 3)):
        forest = _random_forest(rng, nodes, trees)
        for _ in range(30):
            q = rng.uniform(-1, 1, 3)
            state = int(rng.integers(2))
            exclude = forest.root(int(rng.integers(nodes)))
            expected = _brute_force(forest, state, q, exclude)
            assert forest.nearest_per_tree(state, q, exclude_root=exclude) == expected
            for limit in (1, 4):
                assert forest.nearest_per_tree(state, q, exclude_root=exclude, limit=limit) == expected[:limit]
