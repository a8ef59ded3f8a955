"""The search: Hybrid A* trees over ``(x, y, yaw)`` cells, joined by Reeds-Shepp shots.

A tree (:class:`SearchTree`) keeps one *continuous* pose per grid cell (the first, cheapest one
to reach it) and expands a node with every motion primitive at once (:mod:`.primitives`). The
cost of a primitive is its length, times ``reverse_cost`` in reverse, plus penalties for a gear
switch, for steering and for changing the steering; ``f = g + heuristic_weight * h``
(:mod:`.heuristic`). A primitive that collides part-way is cut back to its last free sample (at
least ``min_step_length``), so the search can creep in tight spots; a tree whose open list runs
dry restarts on a twice finer grid (``refine_levels``).

Every few expansions, and at every expansion once the heuristic says the target is near, a tree
tries *analytic shots*: the shortest Reeds-Shepp paths from the node to the target, checked for
collisions; the first free one ends the search.

:func:`run_searches` first tries a direct shot from the start, then runs two trees by default
(``direction="both"``): forward from the start and backward from the goal (the car leaving the
spot, which is easy to search), interleaved one expansion each, each shooting at the other
tree's most promising nodes (its root, the target, included). It stops when a shot joins the
path, when every tree is exhausted, or when the :class:`SearchBudget` is spent: ``max_expansions``
over all trees, and ``time_limit_s`` on ``time_limit_clock`` unless that is 0 (no clock: the
result then depends only on the case and the config).
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import time

import numpy as np

from jaxpark import reeds_shepp as rs

from .arcs import TWO_PI, ArcPath, reversed_path, rs_to_path, wrap
from .config import HybridAStarConfig
from .heuristic import Heuristic, dijkstra
from .primitives import Primitives
from .problem import Problem

__all__ = ["SearchBudget", "SearchResult", "SearchTree", "TightMode", "direct_shot", "run_searches"]


class SearchBudget:
    """When a search must stop: after ``max_expansions`` expansions, and after ``time_limit_s``
    seconds on ``time_limit_clock`` (from this object's creation) unless ``time_limit_s`` is 0."""

    def __init__(self, cfg: HybridAStarConfig):
        self.max_expansions = cfg.max_expansions
        self.time_limit_s = cfg.time_limit_s
        self.clock_name = cfg.time_limit_clock
        self.clock = time.process_time if cfg.time_limit_clock == "cpu" else time.perf_counter
        self.start = self.clock()

    def spent(self, expansions: int) -> str:
        """Why the search must stop now after ``expansions`` expansions, or ``""``."""
        if expansions >= self.max_expansions:
            return f"expansion limit ({self.max_expansions}) reached"
        if self.time_limit_s > 0 and self.clock() - self.start > self.time_limit_s:
            return f"time limit ({self.time_limit_s} s of {self.clock_name} time) reached"
        return ""


@dataclasses.dataclass
class SearchResult:
    """What :func:`run_searches` found: the path (the best partial one when not ``success``)."""

    path: ArcPath
    success: bool
    reason: str
    expansions: int
    shots: int
    nodes: int
    solved_by: str
    tight_expansions: int = 0


@dataclasses.dataclass
class TightMode:
    """How tight nodes are expanded (see :class:`SearchTree`): the problem with the footprint
    inflated by ``tight_margin``, primitives sampled so that this margin covers the sweep, the
    fewest samples a cut primitive keeps, and the children's cells (``cell`` m, ``yaw_bins``
    headings; ``ny`` cells across the lot's height)."""

    prob: Problem
    prims: Primitives
    min_samples: int
    cell: float
    yaw_bins: int
    ny: int

    @classmethod
    def build(cls, prob: Problem, cfg: HybridAStarConfig) -> "TightMode | None":
        if cfg.tight_margin <= 0.0:
            return None
        tcfg = dataclasses.replace(cfg, margin=cfg.tight_margin,
                                   collision_step=min(cfg.collision_step, prob.covering_step(cfg.tight_margin)))
        tprob = Problem(prob.case, tcfg)
        prims = Primitives(tprob, tcfg)
        return cls(tprob, prims, max(1, math.ceil(cfg.tight_min_step_length / prims.step - 1e-9)), cfg.tight_cell,
                   cfg.tight_yaw_bins, int(math.ceil(prob.lot[1] / cfg.tight_cell)) + 1)


class SearchTree:
    """One Hybrid A* tree from ``root`` towards ``target``, advanced one expansion at a time.

    ``backward``: the tree grows from the goal and its paths are driven in reverse order, so a
    primitive driven forwards here is driven in reverse by the car (the costs are swapped).
    When ``other`` (the tree growing the other way) is set, shots aim at its nodes too: a shot
    from node ``a`` to node ``b`` of the other tree joins the two trees into a whole path; the
    other tree's root is the target itself, so a plain shot to the target is one such join.

    A node from which no primitive gets as far as ``tight_reach`` of its length (a car in a
    narrow slot) is *tight*:
    with ``tight`` set it is expanded again with the smaller margin of ``tight``, cut
    primitives down to its shorter minimum are kept, and its children are told apart on much
    finer cells (``tight.cell``, ``tight.yaw_bins``; kept in a set and a dict), so the small
    back-and-forth moves that get a car out of (or into) a slot are not merged away by the grid.
    """

    def __init__(self, prob: Problem, cfg: HybridAStarConfig, prims: Primitives, root, target, backward: bool,
                 level: int = 0, heur: Heuristic | None = None, dist=None, tight: TightMode | None = None):
        self.prob, self.cfg, self.prims = prob, cfg, prims
        self.tight = tight
        self.root, self.target, self.backward = tuple(root), tuple(target), backward
        self.other: SearchTree | None = None
        self.heur = heur if heur is not None else Heuristic(prob, cfg, target, dist)
        W, H = prob.lot
        # Refinement level: each halves the cell size and doubles the heading bins.
        self.level = level
        self.res, self.nyaw = cfg.xy_resolution / 2 ** level, cfg.yaw_bins * 2 ** level
        self.nx, self.ny = int(math.ceil(W / self.res)) + 1, int(math.ceil(H / self.res)) + 1
        n_cells = self.nx * self.ny * self.nyaw
        self.n_cells = n_cells
        self.closed = np.zeros(n_cells, bool)
        self.best_g = np.full(n_cells, np.inf)
        # Fine cells (children of tight nodes): ids from n_cells on, kept in a set and a dict.
        self.fine_closed: set[int] = set()
        self.fine_best: dict[int, float] = {}
        self.tight_expansions = 0
        self.last_tight = False                  # whether the last expansion was a tight one
        dirs = -prims.dirs if backward else prims.dirs
        rev = np.where(dirs < 0, cfg.reverse_cost, 1.0)
        self.cost_per_m = rev + cfg.steer_cost * prims.steer_frac
        self.min_samples = max(1, math.ceil(cfg.min_step_length / prims.step - 1e-9))
        self.tight_reach = cfg.tight_reach * prims.length   # m: a node whose primitives all stop short is tight
        self.kmax = prob.kmax
        # Node storage: NumPy arrays grown by doubling; n nodes in use.
        cap = 1024
        self.pose = np.empty((cap, 3))           # x, y, yaw
        self.g = np.empty(cap)
        self.h = np.empty(cap)                   # heuristic
        self.hrs = np.empty(cap)                 # its Reeds-Shepp part
        self.d = np.empty(cap)                   # signed length of the primitive into the node
        self.parent = np.empty(cap, np.intp)
        self.prim = np.empty(cap, np.intp)
        self.cell = np.empty(cap, np.intp)
        self.tight_node = np.zeros(cap, bool)    # expanded and found tight
        self.n = 0
        x, y, w = (np.array([v], float) for v in self.root)
        h, hr = self.heur(x, y, w)
        self._add(self.root, 0.0, float(h[0]), float(hr[0]), 0.0, -1, -1, int(self.cell_of(x, y, w)[0]))
        self.heap = [(cfg.heuristic_weight * self.h[0], 0, 0)]
        self.counter = 1
        self.expansions = self.shots = 0
        self.since_shot = 10 ** 9
        self.failed_shots = 0
        self.best_node = 0
        self.reason = ""
        self.done = False
        self.path: ArcPath | None = None
        if not math.isfinite(self.h[0]):
            self.done = True
            self.reason = "goal unreachable: the 2-D grid finds no free way for the footprint centre to the spot"

    def refined(self) -> "SearchTree":
        """A fresh tree from the same root on a grid twice as fine (the heuristic is reused)."""
        tree = SearchTree(self.prob, self.cfg, self.prims, self.root, self.target, self.backward,
                          self.level + 1, self.heur, tight=self.tight)
        tree.other = self.other
        if self.other is not None:
            self.other.other = tree
        tree.expansions, tree.shots = self.expansions, self.shots  # totals carry over
        return tree

    def _add(self, pose, g, h, hr, d, parent, prim, cell) -> int:
        k = self.n
        if k == len(self.g):
            for name in ("pose", "g", "h", "hrs", "d", "parent", "prim", "cell", "tight_node"):
                old = getattr(self, name)
                new = np.zeros((2 * len(old),) + old.shape[1:], old.dtype)
                new[:k] = old[:k]
                setattr(self, name, new)
        self.pose[k] = pose
        self.g[k], self.h[k], self.hrs[k], self.d[k] = g, h, hr, d
        self.parent[k], self.prim[k], self.cell[k] = parent, prim, cell
        self.n = k + 1
        return k

    def cell_of(self, x, y, w):
        """Grid cell indices of poses (inside the lot only; ``w`` wrapped to (-pi, pi])."""
        ix = (x * (1.0 / self.res)).astype(np.intp)
        iy = (y * (1.0 / self.res)).astype(np.intp)
        iw = ((w + math.pi) * (self.nyaw / TWO_PI)).astype(np.intp) % self.nyaw
        return (ix * self.ny + iy) * self.nyaw + iw

    def fine_cell_of(self, x, y, w):
        """Ids of the fine cells (``tight.cell`` m, ``tight.yaw_bins`` headings) of poses, from
        ``n_cells`` on."""
        T = self.tight
        res, ny, nyaw = T.cell, T.ny, T.yaw_bins
        ix = (x * (1.0 / res)).astype(np.intp)
        iy = (y * (1.0 / res)).astype(np.intp)
        iw = ((w + math.pi) * (nyaw / TWO_PI)).astype(np.intp) % nyaw
        return self.n_cells + (ix * ny + iy) * nyaw + iw

    def is_closed(self, cell: int) -> bool:
        return bool(self.closed[cell]) if cell < self.n_cells else cell in self.fine_closed

    def close(self, cell: int) -> None:
        if cell < self.n_cells:
            self.closed[cell] = True
        else:
            self.fine_closed.add(cell)

    def chain(self, i) -> ArcPath:
        """The tree's path from its root to node ``i``."""
        ks, ds = [], []
        while i > 0:
            ks.append(self.prims.kappas[self.prim[i]]), ds.append(self.d[i])
            i = self.parent[i]
        return ArcPath(self.root, ks[::-1], ds[::-1])

    def _targets(self):
        """Poses, costs-to-target and ids of the nodes a shot may aim at."""
        if self.other is None:
            return np.array([self.target]), np.zeros(1), None, np.zeros(1, bool)
        o = self.other
        return o.pose[:o.n], o.g[:o.n], o, o.tight_node[:o.n]

    def try_shot(self, i):
        """Shots from node ``i`` to the most promising target nodes; the joined path or None."""
        prob, cfg = self.prob, self.cfg
        start = tuple(self.pose[i])
        poses, cost, other, tight = self._targets()
        if len(poses) > 1:
            # The most promising nodes within shot range (a Reeds-Shepp path is at least as long
            # as the straight line), not in a tight spot (a shot rarely threads into one): the
            # shortest whole paths through them.
            near = np.flatnonzero((np.abs(poses[:, 0] - start[0]) <= cfg.shot_distance)
                                  & (np.abs(poses[:, 1] - start[1]) <= cfg.shot_distance) & ~tight)
            length = self.heur.rs_between(start, poses[near])
            score = length + cost[near]
            keep = length <= cfg.shot_distance
            near, score = near[keep], score[keep]
            order = near[np.argsort(score)[:cfg.shot_targets]]
        else:
            order = np.zeros(1, np.intp)
        shots, meets = [], []
        for k in order.tolist():
            goal = tuple(poses[k])
            try:
                cands = rs.all_paths(start, goal, prob.radius)
            except ValueError:
                continue
            for p in cands[:cfg.shot_candidates]:
                shots.append(rs_to_path(start, p, prob.radius))
                meets.append((k, goal))
        q = prob.first_free(shots, cfg.collision_step)
        if q is None:
            return None
        return self.join(i, shots[q], *meets[q], other)

    def join(self, i, shot: ArcPath, k: int, meet, other) -> ArcPath:
        """The whole path from the case's start to the goal: this tree to node ``i``, ``shot``
        to ``meet`` (node ``k`` of ``other``, or the target), then the other tree to its root."""
        mine = self.chain(i)
        theirs = other.chain(k) if other is not None else ArcPath(meet, [], [])
        node = tuple(self.pose[i])
        if self.backward:
            # theirs: start -> meet; shot: node -> meet; mine: goal -> node.
            pieces = [theirs, reversed_path(shot, meet), reversed_path(mine, node)]
        else:
            # mine: start -> node; shot: node -> meet; theirs: goal -> meet.
            pieces = [mine, shot, reversed_path(theirs, meet)]
        return ArcPath(self.prob.start, [k_ for p in pieces for k_ in p.kappas], [d for p in pieces for d in p.lengths])

    def _cut(self, prob: Problem, prims: Primitives, x, y, w, cw, sw, center):
        """Every primitive of ``prims`` from the pose ``(x, y, w)`` checked against ``prob``:
        the index of its last sample before the first collision (-1: none free) and the samples'
        poses ``(px, py, pw)``. Each primitive runs up to its first colliding sample; the caller
        keeps one cut shorter than the whole arc when it is at least the minimum step long
        (creeping in tight spots)."""
        px = x + cw * prims.lx - sw * prims.ly
        py = y + sw * prims.lx + cw * prims.ly
        pw = w + prims.lw
        hit = prob.collides(px, py, pw, prims.reach, center)
        n = hit.shape[1]
        return np.where(hit.any(axis=1), hit.argmax(axis=1), n) - 1, (px, py, pw)

    def step(self) -> bool:
        """One expansion; returns True when the search has ended (solved or exhausted)."""
        if self.done:
            return True
        prob, cfg, prims = self.prob, self.cfg, self.prims
        closed, heap = self.closed, self.heap
        while heap:
            _, _, i = heapq.heappop(heap)
            if not self.is_closed(int(self.cell[i])):
                break
        else:
            self.done, self.reason = True, "open list exhausted: no collision-free path found"
            return True
        self.close(int(self.cell[i]))
        self.expansions += 1
        if self.h[i] < self.h[self.best_node]:
            self.best_node = i
        # Expand with every primitive at once.
        x, y, w = self.pose[i]
        cw, sw = math.cos(w), math.sin(w)
        center = (x + prob.center_offset * cw, y + prob.center_offset * sw)
        T = self.tight
        # The expansion with the tight margin when tight (with `margin`, no primitive gets as far
        # as tight_reach of its length). A child of a tight node (a fine cell) tries the tight
        # margin first: if no primitive gets that far (less a sample) even so, none does with the
        # larger margin.
        last = None
        if T is not None and self.cell[i] >= self.n_cells:
            last, hit_px = self._cut(T.prob, T.prims, x, y, w, cw, sw, center)
            free = np.where(last >= 0, T.prims.u[last], 0.0)   # free length of each primitive
            self.last_tight = not (free >= self.tight_reach - prims.step).any()
        if last is None or not self.last_tight:
            last_n, px_n = self._cut(prob, prims, x, y, w, cw, sw, center)
            self.last_tight = T is not None and not (np.where(last_n >= 0, prims.u[last_n], 0.0) >= self.tight_reach - 1e-9).any()
            if self.last_tight and last is None:
                last, hit_px = self._cut(T.prob, T.prims, x, y, w, cw, sw, center)
        if self.last_tight:
            P, min_samples, fine = T.prims, T.min_samples, True
            px, py, pw = hit_px
            self.tight_expansions += 1
            self.tight_node[i] = True
        else:
            P, min_samples, fine = prims, self.min_samples, False
            last = last_n
            px, py, pw = px_n
            # Shots (not from tight nodes), more often the closer the node is to the target.
            self.since_shot += 1
            hr = self.hrs[i]
            if self.other is not None and self.other.n > 1:
                hr = min(hr, cfg.shot_near * cfg.shot_every)  # the other tree may be near
            # Shots that keep failing (cluttered lots) are tried less often: the interval grows by
            # its base value per shot_backoff failed shots of this tree.
            backoff = 1.0 + self.failed_shots / cfg.shot_backoff if cfg.shot_backoff > 0 else 1.0
            if hr <= cfg.shot_distance and self.since_shot >= backoff * min(cfg.shot_every, max(1.0, hr / cfg.shot_near)):
                self.since_shot = 0
                self.shots += 1
                path = self.try_shot(i)
                if path is not None:
                    self.path, self.done = path, True
                    return True
                self.failed_shots += 1
        ok = np.flatnonzero(last >= min_samples - 1)
        if not len(ok):
            return False
        last = last[ok]
        ex, ey, ew = px[ok, last], py[ok, last], wrap(pw[ok, last])
        hv, hrs = self.heur(ex, ey, ew)
        cells = self.fine_cell_of(ex, ey, ew) if fine else self.cell_of(ex, ey, ew)
        p_par = self.prim[i]
        length = P.u[last]
        cost = self.cost_per_m[ok] * length + self.g[i]
        if p_par >= 0:
            cost = cost + cfg.steer_change_cost / self.kmax * np.abs(prims.kappas[ok] - prims.kappas[p_par])
            cost = cost + cfg.gear_switch_cost * (prims.dirs[ok] != prims.dirs[p_par])
        best_g, wgt = self.best_g, cfg.heuristic_weight
        fine_closed, fine_best = self.fine_closed, self.fine_best
        signed = prims.dirs[ok] * length
        own = self.cell[i]
        for q, (j, cj, hj, gj) in enumerate(zip(ok.tolist(), cells.tolist(), hv.tolist(), cost.tolist())):
            if cj == own or not hj < math.inf:
                continue
            if fine:
                if cj in fine_closed or gj >= fine_best.get(cj, math.inf) - 1e-9:
                    continue
                fine_best[cj] = gj
            else:
                if closed[cj] or gj >= best_g[cj] - 1e-9:
                    continue
                best_g[cj] = gj
            k = self._add((ex[q], ey[q], ew[q]), gj, hj, hrs[q], signed[q], i, j, cj)
            heapq.heappush(heap, (gj + wgt * hj, self.counter, k))
            self.counter += 1
        return False


def direct_shot(prob: Problem, cfg: HybridAStarConfig) -> ArcPath | None:
    """A collision-free Reeds-Shepp path straight from the start to the goal, if one is."""
    try:
        cands = rs.all_paths(prob.start, prob.goal, prob.radius)
    except ValueError:
        return None
    shots = [rs_to_path(prob.start, p, prob.radius) for p in cands[:cfg.shot_candidates] if p.length <= cfg.shot_distance]
    q = prob.first_free(shots, cfg.collision_step) if shots else None
    return None if q is None else shots[q]


def run_searches(prob: Problem, cfg: HybridAStarConfig, prims: Primitives, budget: SearchBudget) -> SearchResult:
    """A direct shot, then the forward and/or backward trees, interleaved one expansion each,
    until one is solved, all are exhausted or ``budget`` is spent. A tree is only built (2-D
    Dijkstra and all) when it is first needed."""
    shot = direct_shot(prob, cfg)
    if shot is not None:
        return SearchResult(shot, True, "", 0, 1, 1, "direct shot")
    kinds = {"forward": [False], "backward": [True], "both": [False, True]}[cfg.direction]
    searches: list[SearchTree] = []
    tight = TightMode.build(prob, cfg)
    # The 2-D distance fields of all trees, relaxed together.
    # (The forward tree aims at the goal, the backward tree at the start.)
    fields = dijkstra(prob, cfg.grid_resolution, [prob.start if b else prob.goal for b in kinds])[0]

    def build(backward: bool) -> SearchTree:
        root, target = (prob.goal, prob.start) if backward else (prob.start, prob.goal)
        tree = SearchTree(prob, cfg, prims, root, target, backward=backward, dist=fields[kinds.index(backward)],
                          tight=tight)
        if not backward:
            tree.since_shot = 0  # the direct shot just failed from this very pose
        if searches:
            tree.other, searches[0].other = searches[0], tree
        searches.append(tree)
        return tree

    reason = ""
    solved = None
    turn = 0
    # The trees take turns, one expansion each, except that a tree in a tight spot keeps its turn
    # while its expansions are tight: getting a car out of a slot takes many small moves, which
    # should not cost the other tree's expansions too.
    while solved is None:
        if len(searches) < len(kinds):
            build(kinds[len(searches)])
        if all(s.done for s in searches):
            reason = "; ".join(f"{'backward' if s.backward else 'forward'}: {s.reason}" for s in searches)
            break
        reason = budget.spent(sum(s.expansions for s in searches))
        if reason:
            break
        q = turn % len(searches)
        s = searches[q]
        if s.step():
            if s.path is not None:
                solved = s
                break
            if s.level < cfg.refine_levels and "exhausted" in s.reason:
                searches[q] = s.refined()  # cells too coarse for a tight spot: refine
        elif s.last_tight:
            continue
        turn += 1
    if solved is not None:
        path = solved.path
    else:
        fwd = [s for s in searches if not s.backward]
        path = fwd[0].chain(fwd[0].best_node) if fwd else ArcPath(prob.start, [], [])
    return SearchResult(path, solved is not None, reason, sum(s.expansions for s in searches),
                        1 + sum(s.shots for s in searches), 1 + sum(s.n for s in searches),
                        "" if solved is None else ("backward tree" if solved.backward else "forward tree"),
                        sum(s.tight_expansions for s in searches))
