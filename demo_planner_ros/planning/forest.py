"""The planner's trees: nodes (configuration + constraint-graph state), edges, and tree membership.

Nodes of one state live in one contiguous array, so a nearest-neighbour query is a single vectorized
distance computation. Trees merge when an edge links them; membership is a union-find over tree ids
whose root table is relabelled on merge (there are few trees, many nodes).
"""

from __future__ import annotations

import bisect
import heapq
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from demo_planner_ros.scene.joint_space import BOUNDED, JointSpace


@dataclass
class Edge:
    """An edge to `other`; `via` holds the intermediate (q, state index) waypoints of a transition
    (approach, grasp, lift), ordered from this node towards `other`. `length`: joint-space distance
    between the two nodes (computed once: the cheapest-path search reads it for every edge)."""

    other: int
    via: tuple[tuple[np.ndarray, int], ...] = ()
    length: float = 0.0


# Nearest nodes looked at before nearest_per_tree falls back to a full sort.
_CANDIDATES = 64
# Trees beyond the candidates searched one masked pass each up to this many; more, one sort.
_MASKED_SEARCH_TREES = 8


class _StateNodes:
    """Growable contiguous storage of the nodes of one state, with each node's squared norm so
    that distance ranking is one matrix-vector product (|x|^2 - 2 x.q, the same order as |x - q|^2).
    In a space with continuous joints the ranking is the squared distance itself (wrapped)."""

    def __init__(self, nq: int, capacity: int = 256, space: JointSpace = BOUNDED):
        self.space = space
        self.q = np.empty((capacity, nq))
        self.sq_norm = np.empty(capacity)
        self.ids = np.empty(capacity, dtype=np.int64)
        self.count = 0

    def add(self, node: int, q: np.ndarray) -> None:
        if self.count == len(self.ids):
            self.q = np.concatenate([self.q, np.empty_like(self.q)])
            self.sq_norm = np.concatenate([self.sq_norm, np.empty_like(self.sq_norm)])
            self.ids = np.concatenate([self.ids, np.empty_like(self.ids)])
        self.q[self.count] = q
        self.sq_norm[self.count] = float(np.dot(q, q))
        self.ids[self.count] = node
        self.count += 1

    def ranking(self, q: np.ndarray) -> np.ndarray:
        """|x - q|^2 - |q|^2 for every stored x (|x - q|^2 where joints wrap): ranks nodes by distance to q."""
        n = self.count
        if self.space.wrapping:
            d = self.space.difference(q, self.q[:n])
            return np.einsum("ij,ij->i", d, d)
        return self.sq_norm[:n] - 2.0 * (self.q[:n] @ q)


@dataclass
class Forest:
    nq: int
    num_states: int
    q: list[np.ndarray] = field(default_factory=list)
    state: list[int] = field(default_factory=list)
    edges: list[list[Edge]] = field(default_factory=list)
    space: JointSpace = BOUNDED          # how node distances are measured (continuous joints wrap)

    def __post_init__(self) -> None:
        self._by_state = [_StateNodes(self.nq, space=self.space) for _ in range(self.num_states)]
        self._tree_root = np.empty(0, dtype=np.int64)
        self._node_tree_array = np.empty(64, dtype=np.int64)
        self._state_roots: list[set[int]] = [set() for _ in range(self.num_states)]
        self._states_with_nodes: list[int] = []

    # ------------------------------------------------------------------------------- building
    @property
    def num_nodes(self) -> int:
        return len(self.q)

    @property
    def num_trees(self) -> int:
        return len(self._tree_root)

    def new_tree(self) -> int:
        self._tree_root = np.append(self._tree_root, len(self._tree_root))
        return len(self._tree_root) - 1

    def add_node(self, q: np.ndarray, state: int, tree: int) -> int:
        node = len(self.q)
        self.q.append(np.array(q, dtype=float))
        self.state.append(state)
        self.edges.append([])
        if node == len(self._node_tree_array):
            self._node_tree_array = np.concatenate([self._node_tree_array, np.empty_like(self._node_tree_array)])
        self._node_tree_array[node] = tree
        self._by_state[state].add(node, q)
        if self._by_state[state].count == 1:
            bisect.insort(self._states_with_nodes, state)
        self._state_roots[state].add(self.root(node))
        return node

    def connect(self, a: int, b: int, via: tuple[tuple[np.ndarray, int], ...] = ()) -> None:
        """Add the edge a-b (both directions) and merge their trees."""
        length = self.space.distance(self.q[a], self.q[b])
        self.edges[a].append(Edge(b, via, length))
        self.edges[b].append(Edge(a, tuple(reversed(via)), length))
        ra, rb = self.root(a), self.root(b)
        if ra != rb:
            keep, drop = min(ra, rb), max(ra, rb)
            self._tree_root[self._tree_root == drop] = keep
            for roots in self._state_roots:
                if drop in roots:
                    roots.discard(drop)
                    roots.add(keep)

    # -------------------------------------------------------------------------------- queries
    def root(self, node: int) -> int:
        return int(self._tree_root[self._node_tree_array[node]])

    def roots_of(self, nodes: np.ndarray) -> np.ndarray:
        """Tree of each node (vectorized `root`)."""
        return self._tree_root[self._node_tree_array[nodes]]

    def same_tree(self, a: int, b: int) -> bool:
        return self.root(a) == self.root(b)

    def states_with_nodes(self) -> list[int]:
        """Ascending indices of the states that have nodes (kept as nodes come: the search asks
        every iteration). Read only."""
        return self._states_with_nodes

    def trees_in(self, state: int) -> set[int]:
        """The roots of the trees with nodes in `state` (a copy)."""
        return set(self._state_roots[state])

    def holds_several_trees(self, state: int) -> bool:
        """Whether the nodes of `state` belong to more than one tree."""
        return len(self._state_roots[state]) > 1

    def nearest(self, state: int, q: np.ndarray) -> int:
        """Nearest node to q among the nodes of `state` (Euclidean joint-space distance, `space`'s)."""
        nodes = self._by_state[state]
        return int(nodes.ids[int(np.argmin(nodes.ranking(q)))])

    def smaller_tree(self, state: int, a: int, b: int) -> int | None:
        """Of trees `a` and `b` (roots), the one with fewer nodes in `state`; None unless both have
        nodes there."""
        roots = self._state_roots[state]
        if a == b or a not in roots or b not in roots:
            return None
        tree = self._trees_of_state(state)
        return a if np.count_nonzero(tree == a) <= np.count_nonzero(tree == b) else b

    def _trees_of_state(self, state: int) -> np.ndarray:
        """Tree of each node of `state`, in storage order."""
        nodes = self._by_state[state]
        return self.roots_of(nodes.ids[:nodes.count])

    def nearest_in_tree(self, state: int, q: np.ndarray, root: int) -> int:
        """Nearest node to q among the nodes of `state` in tree `root` (which has some there)."""
        nodes = self._by_state[state]
        ranking = np.where(self._trees_of_state(state) == root, nodes.ranking(q), np.inf)
        return int(nodes.ids[int(np.argmin(ranking))])

    def random_node_in_tree(self, state: int, root: int, rng: np.random.Generator) -> int:
        nodes = self._by_state[state]
        members = nodes.ids[:nodes.count][self._trees_of_state(state) == root]
        return int(members[rng.integers(len(members))])

    def random_node(self, state: int, rng: np.random.Generator) -> int:
        nodes = self._by_state[state]
        return int(nodes.ids[rng.integers(nodes.count)])

    def nearest_per_tree(self, state: int, q: np.ndarray, exclude_root: int | None = None,
                         limit: int | None = None) -> list[int]:
        """For every tree with nodes in `state` (but `exclude_root`'s), its node nearest to q,
        nearest trees first; only the first `limit` trees when given."""
        nodes = self._by_state[state]
        others = self._state_roots[state] - {exclude_root}
        if not others:
            return []
        ids = nodes.ids[:nodes.count]
        d = nodes.ranking(q)
        roots = self._trees_of_state(state)
        wanted = len(others) if limit is None else min(limit, len(others))
        best: dict[int, int] = {}            # root -> index of its nearest node
        if nodes.count > 4 * _CANDIDATES and len(others) > _MASKED_SEARCH_TREES:
            # The first node of each tree in distance order is that tree's nearest: when the nearest
            # candidates hold all the trees wanted, they are the answer, without sorting every node.
            # (With few trees the masked passes below are cheaper: 79 against 159 us a call, iiwa shelf_3.)
            candidates = np.argpartition(d, _CANDIDATES)[:_CANDIDATES]
            for k in candidates[np.argsort(d[candidates])]:
                root = int(roots[k])
                if root in others and root not in best:
                    best[root] = int(k)
                    if len(best) == wanted:
                        return [int(ids[i]) for i in best.values()]
        missing = others - best.keys()
        if len(missing) <= _MASKED_SEARCH_TREES:
            for root in missing:          # one vectorized pass per far tree
                best[root] = int(np.argmin(np.where(roots == root, d, np.inf)))
        else:
            order = np.lexsort((d, roots))          # by root, then distance
            sorted_roots = roots[order]
            first = order[np.flatnonzero(np.r_[True, sorted_roots[1:] != sorted_roots[:-1]])]
            best = {int(roots[k]): int(k) for k in first if int(roots[k]) in others}
        nearest_first = sorted(best.values(), key=lambda k: d[k])
        return [int(ids[k]) for k in nearest_first][:limit]

    def path(self, start: int, goal: int, transition_cost: float = 10.0) -> list[tuple[int, Edge | None]]:
        """Cheapest node chain from start to goal, each node with the edge that reached it.

        Edge cost = joint-space length (+ `transition_cost` for an edge through a grasp or release),
        so the path does not regrasp or wander when the merged trees offer a shorter way."""
        best = {start: 0.0}
        previous: dict[int, tuple[int, Edge] | None] = {start: None}
        heap = [(0.0, start)]
        done: set[int] = set()
        while heap:
            cost, node = heapq.heappop(heap)
            if node in done:
                continue
            done.add(node)
            if node == goal:
                break
            for edge in self.edges[node]:
                step = edge.length + transition_cost if edge.via else edge.length
                new = cost + step
                if new < best.get(edge.other, np.inf):
                    best[edge.other] = new
                    previous[edge.other] = (node, edge)
                    heapq.heappush(heap, (new, edge.other))
        if goal not in done:
            return []
        out: list[tuple[int, Edge | None]] = []
        node = goal
        while True:
            link = previous[node]
            out.append((node, link[1] if link else None))
            if link is None:
                break
            node = link[0]
        return out[::-1]

    def remove_edge(self, a: int, b: int) -> None:
        """Drop the edge a-b (found invalid on a finer check); call `rebuild_trees` afterwards."""
        self.edges[a] = [e for e in self.edges[a] if e.other != b]
        self.edges[b] = [e for e in self.edges[b] if e.other != a]

    def rebuild_trees(self) -> None:
        """Recompute tree membership from the edges (connected components), after edge removals."""
        n = self.num_nodes
        label = np.full(n, -1, dtype=np.int64)
        count = 0
        for seed in range(n):
            if label[seed] >= 0:
                continue
            label[seed] = count
            queue = deque([seed])
            while queue:
                node = queue.popleft()
                for edge in self.edges[node]:
                    if label[edge.other] < 0:
                        label[edge.other] = count
                        queue.append(edge.other)
            count += 1
        self._node_tree_array[:n] = label
        self._tree_root = np.arange(count, dtype=np.int64)
        self._state_roots = [set() for _ in range(self.num_states)]
        for node in range(n):
            self._state_roots[self.state[node]].add(int(label[node]))
