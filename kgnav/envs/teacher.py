"""Teachers: the shortest-path oracle and the R2R teacher of the global action space."""

from __future__ import annotations

import numpy as np

from .grid_env import GridNavEnv
from .nav_env import GraphNavEnv
from .nav_state import NavState


def _state(env: GraphNavEnv) -> NavState:
    if env.state is None:
        from kgnav.errors import ConfigError

        raise ConfigError("teacher", "no episode", fix="reset the environment first")
    return env.state


def off_path(s: NavState) -> float:
    """Distance (m) from the agent to the closest viewpoint of the episode's reference path."""
    g = s.scene.graph
    path = [g.index_of[v] for v in s.task.episode.path]
    return float(g.distances[s.node, path].min())


def stop_action(env: GraphNavEnv) -> int:
    """Stop, naming the target object when one of the current viewpoint's label slots holds it."""
    s = _state(env)
    target = s.task.episode.obj_id
    if target is not None and not env.local and target in s.scene.object_index:
        k = s.scene.object_index[target]
        slots = env._tables[s.scene.scan].slots[s.node]
        hit = np.flatnonzero(slots == k)
        if hit.size and s.labels is not None and s.labels[s.node, hit[0]] >= 0:
            return env.stop_action + 1 + int(hit[0])
    return env.stop_action


def shortest_path_action(env: GraphNavEnv) -> int:
    """The oracle: the next hop of the shortest path to the nearest goal, or stop there.

    The nearest goal is the nearest viewpoint from which the target is visible (REVERIE, houses), the
    goal viewpoint (R2R) or the nearest goal of an ASKNAV task. One hop in either action layout (the
    neighbour's node, or its slot in the local layout): the single-step direct intervention of AKCR-AH
    Sec. 3.4 (k = 1 action per request, Sec. 6.1.2).
    """
    s = _state(env)
    if env.at_goal(s.node):
        return stop_action(env)
    g = s.scene.graph
    nbrs = g.neighbor_indices(s.node)
    d = g.weights[g.indptr[s.node] : g.indptr[s.node + 1]] + s.goal_distance[nbrs]
    return env.move_action(int(nbrs[int(np.argmin(d))]))


def r2r_teacher_action(env: GraphNavEnv) -> int:
    """The R2R teacher for the global action space.

    The unvisited explored node v minimising d(current, v) + d(v, goal), or stop at the goal (DUET's
    teacher rule). In the local layout, which cannot jump to a frontier node, the shortest-path step.
    """
    s = _state(env)
    if env.local:
        return shortest_path_action(env)
    if env.at_goal(s.node):
        return stop_action(env)
    n = s.scene.graph.num_nodes
    frontier = np.flatnonzero(s.frontier[:n])
    if frontier.size == 0:
        return shortest_path_action(env)
    cost = s.scene.graph.distances[s.node, frontier] + s.goal_distance[frontier]
    return int(frontier[int(np.argmin(cost))])


def grid_teacher_action(env: GridNavEnv) -> int:
    """The next action of an A* path to the goal state; "stay" there (and on an unreachable goal)."""
    from kgnav.graph.grid import STAY, astar

    path = astar(env.world, env.state, env.goal) if env.state != env.goal else [env.state]
    if len(path) < 2:
        return STAY
    return next(a for a in range(4) if env.world.step(env.state, a) == path[1])
