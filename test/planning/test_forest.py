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


def _several_trees_brute_force(forest: Forest, state: int) -> bool:
    return len({forest.root(n) for n in range(forest.num_nodes) if forest.state[n] == state}) > 1


def test_holds_several_trees_follows_merges_and_rebuilds():
    rng = np.random.default_rng(1)
    forest = Forest(nq=3, num_states=4)
    ids = [forest.new_tree() for _ in range(30)]
    for _ in range(300):
        forest.add_node(rng.uniform(-1, 1, 3), int(rng.integers(4)), ids[int(rng.integers(30))])
    seen = set()
    for _ in range(120):
        a, b = (int(x) for x in rng.integers(forest.num_nodes, size=2))
        forest.connect(a, b)
        flags = [forest.holds_several_trees(s) for s in range(4)]
        assert flags == [_several_trees_brute_force(forest, s) for s in range(4)]
        seen.update(flags)
    assert seen == {True, False}          # the forest went from many trees per state to one
    forest.remove_edge(*next((a, e.other) for a in range(forest.num_nodes) for e in forest.edges[a]))
    forest.rebuild_trees()
    assert [forest.holds_several_trees(s) for s in range(4)] == [_several_trees_brute_force(forest, s)
                                                                 for s in range(4)]


def test_smaller_tree_and_its_nodes_in_a_state():
    rng = np.random.default_rng(3)
    for _ in range(20):
        forest = _random_forest(rng, 300, 12)
        roots = sorted({forest.root(n) for n in range(forest.num_nodes) if forest.state[n] == 0})
        a, b = (int(r) for r in rng.choice(roots, 2, replace=False))
        q = rng.uniform(-1, 1, 3)
        count = {r: sum(1 for n in range(forest.num_nodes) if forest.state[n] == 0 and forest.root(n) == r)
                 for r in (a, b)}
        smaller = a if count[a] <= count[b] else b
        wanted = min((n for n in range(forest.num_nodes) if forest.state[n] == 0 and forest.root(n) == smaller),
                     key=lambda n: float(np.sum((forest.q[n] - q) ** 2)))
        assert forest.smaller_tree(0, a, b) == smaller
        assert forest.nearest_in_tree(0, q, smaller) == wanted
        assert forest.smaller_tree(0, a, a) is None
        members = {forest.random_node_in_tree(0, smaller, rng) for _ in range(200)}
        assert members == {n for n in range(forest.num_nodes) if forest.state[n] == 0 and forest.root(n) == smaller}
    forest = Forest(nq=3, num_states=2)
    only, elsewhere = forest.new_tree(), forest.new_tree()
    forest.add_node(np.zeros(3), 0, only)
    forest.add_node(np.ones(3), 1, elsewhere)
    assert forest.smaller_tree(0, only, elsewhere) is None   # no node of it in state 0


def test_states_with_nodes_are_the_states_holding_nodes_in_ascending_order():
    rng = np.random.default_rng(3)
    forest = Forest(nq=2, num_states=6)
    tree = forest.new_tree()
    for _ in range(12):
        forest.add_node(rng.uniform(-1, 1, 2), int(rng.choice([4, 1, 5, 1])), tree)
        assert forest.states_with_nodes() == sorted(set(forest.state))
    assert forest.states_with_nodes() == [1, 4, 5]
