"""The search tree: UCT selection with TorchRL's ``UCBScore``, batched evaluation with a
virtual loss, mean-return backup with visit counts, anytime stopping.

The tree is over sequences of discrete actions (indices into the goal set), one per level;
a level lasts ``period`` control steps. Its statistics live in flat arrays, one row per node
and one column per action: ``visits[node, a]`` and ``value_sum[node, a]``, the sum of the
normalised returns backed up through the edge (node, a). A node's children are created the
first time an edge is taken (expansion).

One *round* selects ``batch`` paths one after another, each edge taken adding a virtual loss
(one visit with a return of ``-virtual_loss``) so that later paths of the round spread out;
the caller's ``evaluate`` then scores all paths of the round in one call and returns their
per-step rewards; backup replaces each virtual loss by the real return.

Returns. For a path with per-step rewards ``r_0 .. r_{H-1}`` (H = depth x period + tail
control steps; rewards of steps below the path's last tree level, and of the ``tail`` steps
after the tree's last level, come from the evaluator's rollout policy: they are the leaf's
value estimate), the return backed up through the edge at level k is the discounted
reward-to-go from that level's first step, divided by the discounted length of the rest of
the horizon:

    G_k = sum_{t >= k P} gamma^(t - k P) r_t  /  sum_{t >= k P} gamma^(t - k P)

so every value is a mean per-step reward in [-1, 1] whatever the level (UCB's exploration
constant then means the same at every level). The action chosen at the root is the most
visited one (ties: the higher mean return), or with ``final="best_path"`` the first action
of the best path any simulation scored (ties: the more visited).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.modules.mcts.scores import UCBScore

#: ``SearchTree``'s ways to choose the root's action
FINAL_CHOICES = ("visits", "best_path")


@dataclass
class SearchResult:
    """What one search found, for the policy and for diagnostics (root statistics)."""

    action: int  #: the chosen action index (most visited at the root, or ``final``'s)
    visits: np.ndarray  #: (A,) root visit counts
    values: np.ndarray  #: (A,) root mean returns (NaN where never visited)
    best_returns: np.ndarray  #: (A,) per root action its best path's return (NaN: never tried)
    simulations: int  #: simulations completed (fewer than asked if the time ran out)
    nodes: int  #: nodes in the tree
    elapsed_s: float  #: wall time of the search


class SearchTree:
    """A UCT tree over ``n_actions`` actions per level and ``depth`` levels.

    Args:
        n_actions: actions per node (>= 1).
        depth: tree levels (>= 1).
        period: control steps per level (>= 1).
        gamma: discount per control step, in (0, 1].
        exploration: ``c`` of ``UCBScore``: score = mean + c sqrt(N_parent) / (1 + n).
        virtual_loss: return counted for a simulation in flight.
        max_nodes: node capacity (a search of S simulations needs at most S + 1).
        tail: control steps scored after the tree's last level (the leaf value's rollout).
        widening: progressive widening below the root (None: off). A node whose edges have
            been taken ``n`` times so far may try only its first ``1 + floor(n ** widening)``
            actions in ``child_order`` (in (0, 1]; 0.5: 1, 2, 2, 2, 3 ... actions after 0, 1,
            2, 3, 4 ... visits). Without it every node tries all ``n_actions`` before taking
            any twice, so 256 simulations over 20 actions grow the tree two levels deep.
        child_order: (n_actions, n_actions) int: row ``a`` lists every action in the order a
            node reached by action ``a`` widens to (needed with ``widening``).
        final: how the root's action is chosen: ``visits`` (the most visited) or
            ``best_path`` (the first action of the highest-return path simulated: with a
            deterministic model a first action is worth its best continuation, where its
            mean return averages in every continuation tried once).
    """

    def __init__(
        self,
        n_actions: int,
        depth: int,
        period: int,
        gamma: float,
        exploration: float,
        virtual_loss: float = 1.0,
        max_nodes: int = 1024,
        tail: int = 0,
        widening: float | None = None,
        child_order: np.ndarray | None = None,
        final: str = "visits",
    ) -> None:
        if final not in FINAL_CHOICES:
            raise ValueError(
                f"the search's final choice must be one of {FINAL_CHOICES}, got {final!r}"
            )
        self.final = final
        if n_actions < 1:
            raise ValueError("the search needs at least one action (an empty goal set)")
        if depth < 1 or period < 1:
            raise ValueError(f"the search needs depth >= 1 and period >= 1, got {depth}, {period}")
        if tail < 0:
            raise ValueError(f"the search's tail must be >= 0 steps, got {tail}")
        if widening is not None:
            if not 0 < widening <= 1:
                raise ValueError(f"the search's widening must lie in (0, 1], got {widening}")
            order = None if child_order is None else np.asarray(child_order)
            if (
                order is None
                or order.shape != (n_actions, n_actions)
                or any(sorted(row) != list(range(n_actions)) for row in order.tolist())
            ):
                raise ValueError(
                    "widening needs child_order: for each action a permutation of all "
                    f"{n_actions} actions"
                )
            child_order = order
        self.widening, self.child_order = widening, child_order
        self._every_action = np.arange(n_actions)  # the actions a plain node chooses among
        self.n_actions, self.depth, self.period = n_actions, depth, period
        self.gamma = gamma
        self.virtual_loss = virtual_loss
        self.score = UCBScore(c=exploration)
        self.horizon = depth * period + tail  #: control steps a path's rewards cover
        self._weights = self._return_weights()  # (depth, H)
        self._capacity = max_nodes
        self.reset()

    def reset(self) -> None:
        """An empty tree: the root only."""
        a = self.n_actions
        self.visits = np.zeros((self._capacity, a))
        self.value_sum = np.zeros((self._capacity, a))
        self.children = np.full((self._capacity, a), -1, dtype=np.int64)
        self.incoming = np.full(self._capacity, -1, dtype=np.int64)  #: the action into a node
        self.best_return = np.full(a, -np.inf)  #: per root action, its best path's return
        self.n_nodes = 1
        self.simulations = 0

    def _return_weights(self) -> np.ndarray:
        """(depth, H) weights turning step rewards into each level's normalised return."""
        h, p = self.horizon, self.period
        weights = np.zeros((self.depth, h))
        for k in range(self.depth):
            discounts = self.gamma ** np.arange(h - k * p)
            weights[k, k * p :] = discounts / discounts.sum()
        return weights

    # -- one search ---------------------------------------------------------------------
    def search(
        self,
        evaluate: Callable[[np.ndarray], np.ndarray],
        n_simulations: int,
        batch: int,
        time_budget_s: float | None = None,
        default_action: int = 0,
    ) -> SearchResult:
        """Run up to ``n_simulations`` simulations from the root (the tree is kept, so a
        second call continues it).

        ``evaluate(paths)`` gets ``paths`` (B, depth) int, the action of every level (-1
        below a path's last tree level: the evaluator's rollout policy acts there), and
        returns the per-step rewards (B, H). Anytime: with ``time_budget_s`` the search
        stops after the round during which the budget ran out, and returns the best action
        found so far (``default_action`` if not one simulation finished).
        """
        if n_simulations < 1:
            raise ValueError(f"the search needs at least 1 simulation, got {n_simulations}")
        if batch < 1:
            raise ValueError(f"the search batch must be >= 1, got {batch}")
        start = time.perf_counter()
        done = 0
        while done < n_simulations:
            if time_budget_s is not None and time.perf_counter() - start >= time_budget_s:
                break
            paths, nodes = self.select(min(batch, n_simulations - done))
            rewards = np.asarray(evaluate(paths), dtype=float)
            if rewards.shape != (len(paths), self.horizon):
                raise ValueError(
                    f"evaluate returned rewards of shape {rewards.shape}, expected "
                    f"{(len(paths), self.horizon)}"
                )
            if not np.isfinite(rewards).all():
                raise ValueError("evaluate returned non-finite rewards")
            self.backup(paths, nodes, rewards)
            done += len(paths)
        return self.result(default_action, time.perf_counter() - start)

    def select(self, batch: int) -> tuple[np.ndarray, np.ndarray]:
        """``batch`` paths chosen by UCB, each with a virtual loss on its edges.

        Returns ``paths`` (B, depth) action indices (-1 below the path's end) and ``nodes``
        (B, depth) the node each edge leaves (-1 likewise).
        """
        paths = np.full((batch, self.depth), -1, dtype=np.int64)
        nodes = np.full((batch, self.depth), -1, dtype=np.int64)
        for b in range(batch):
            node = 0
            for level in range(self.depth):
                action = self.choose(node)
                paths[b, level], nodes[b, level] = action, node
                new_edge = self.visits[node, action] == 0
                self.visits[node, action] += 1
                self.value_sum[node, action] -= self.virtual_loss
                if new_edge:  # expansion: the path ends at the new child
                    self._add_child(node, action)
                    break
                node = self._child(node, action)
        return paths, nodes

    def choose(self, node: int) -> int:
        """The action UCB picks at ``node``: an untried action first (in index order; with
        widening, in ``child_order`` among the actions the node may try so far), else the
        highest ``UCBScore`` among them."""
        visits = self.visits[node]
        if self.widening is not None and node != 0:
            allowed = 1 + int(visits.sum() ** self.widening)
            actions = self.child_order[self.incoming[node], :allowed]
        else:
            actions = self._every_action
        untried = actions[visits[actions] == 0]
        if len(untried):
            return int(untried[0])
        stats = TensorDict(
            {
                "win_count": torch.from_numpy(self.value_sum[node, actions]),
                "visits": torch.from_numpy(visits[actions]),
                "total_visits": torch.tensor(visits.sum(), dtype=torch.float64),
            },
            batch_size=[],
        )
        return int(actions[int(self.score(stats)["score"].argmax())])

    def backup(self, paths: np.ndarray, nodes: np.ndarray, rewards: np.ndarray) -> None:
        """Replace each path's virtual losses by the returns of its rewards (B, H)."""
        returns = rewards @ self._weights.T  # (B, depth): G_k for every level
        np.maximum.at(self.best_return, paths[:, 0], returns[:, 0])
        for b in range(len(paths)):
            for level in range(self.depth):
                node, action = nodes[b, level], paths[b, level]
                if node < 0:
                    break
                self.value_sum[node, action] += self.virtual_loss + returns[b, level]
        self.simulations += len(paths)

    def result(self, default_action: int = 0, elapsed_s: float = 0.0) -> SearchResult:
        visits = self.visits[0].copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            values = np.where(visits > 0, self.value_sum[0] / visits, np.nan)
        if visits.sum() == 0:
            action = default_action
        elif self.final == "best_path":
            action = int(np.lexsort((-visits, -self.best_return))[0])
        else:
            ranked = np.lexsort((-np.nan_to_num(values, nan=-np.inf), -visits))
            action = int(ranked[0])
        best = np.where(np.isfinite(self.best_return), self.best_return, np.nan)
        return SearchResult(action, visits, values, best, self.simulations, self.n_nodes, elapsed_s)

    # -- nodes --------------------------------------------------------------------------
    def _add_child(self, node: int, action: int) -> None:
        if self.n_nodes == self._capacity:
            self._grow()
        self.children[node, action] = self.n_nodes
        self.incoming[self.n_nodes] = action
        self.n_nodes += 1

    def _child(self, node: int, action: int) -> int:
        return int(self.children[node, action])

    def _grow(self) -> None:
        extra = self._capacity
        self.visits = np.concatenate((self.visits, np.zeros_like(self.visits)))
        self.value_sum = np.concatenate((self.value_sum, np.zeros_like(self.value_sum)))
        self.children = np.concatenate((self.children, np.full_like(self.children, -1)))
        self.incoming = np.concatenate((self.incoming, np.full_like(self.incoming, -1)))
        self._capacity += extra
