"""DDSA: the Distributed Deterministic Spiral Algorithm (Fricke et al. 2016), adapted to our world.

Robot i (= agent index + 1) of N runs a clockwise square spiral out of the nest made of unit moves of
``gap_m`` g, legs N, E, S, W per circuit j with lengths (in g)

    j = 0:  i, i, 2i, 2i            j >= 1:  2i + (2j-1)N, 2i + (2j-1)N, 2i + 2jN, 2i + 2jN

so loop j has half-width h_j = i + jN and the N spirals interleave: every track x = +-m g, y = +-m g
(m >= 1) is driven by exactly one robot (docs/reference.md §3.2). Waypoints are anchored on
that lattice; a waypoint within ``hit_radius_m`` counts as reached and the next move is consumed. On a find
(the world's pick-up: the holding flag rises) the robot drives to the nest, back to the find point, and
resumes toward the waypoint it was heading to. Edge modes: ``argos`` (the reference rule: an out-of-range
waypoint becomes the robot's position and the move is consumed) and ``clean`` (keep the ideal lattice and
skip the moves outside the arena; once a robot's spiral has left the arena on every side it starts again
from the nest).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import ScriptedController, check_choice, check_range, distance, drive_to, in_range

SEARCHING, RETURN_TO_NEST, RETURN_TO_SEARCH = 0, 1, 2
MODE_NAMES = ("SEARCHING", "RETURN_TO_NEST", "RETURN_TO_SEARCH")
EDGE_MODES = ("argos", "clean")
#: leg directions N, E, S, W with N = +y, E = +x (a rotation of ARGoS's axes; equivalent in a square arena)
LEG_DIRECTIONS = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, -1.0], [-1.0, 0.0]])
_MAX_MOVES_PER_STEP = 100_000  # a guard: no step can consume more moves than this


def leg_length(i, n: int, circuit, leg):
    """Length in moves of leg ``leg`` (0..3 = N, E, S, W) of circuit ``circuit`` for robot i of n (arrays ok)."""
    i, circuit, leg = np.asarray(i), np.asarray(circuit), np.asarray(leg)
    first = np.where(leg < 2, i, 2 * i)
    later = np.where(leg < 2, 2 * i + (2 * circuit - 1) * n, 2 * i + 2 * circuit * n)
    return np.where(circuit == 0, first, later)


def spiral_corners(i: int, n: int, n_circuits: int) -> list[tuple[int, int]]:
    """The corners (in units of g) of robot i's spiral for ``n_circuits`` circuits, nest at the origin."""
    x = y = 0
    out = []
    for j in range(n_circuits):
        for leg in range(4):
            dx, dy = LEG_DIRECTIONS[leg].astype(int)
            length = int(leg_length(i, n, j, leg))
            x, y = x + dx * length, y + dy * length
            out.append((x, y))
    return out


@dataclass
class DDSAState:
    """DDSA's memory over (n_envs, n_agents): mode, spiral position, stored find point, last holding flag."""

    n_envs: int
    robot: np.ndarray  # (B, N) spiral number i = agent index + 1
    mode: np.ndarray  # (B, N) SEARCHING / RETURN_TO_NEST / RETURN_TO_SEARCH
    circuit: np.ndarray  # (B, N) circuit j of the current waypoint's move
    leg: np.ndarray  # (B, N) leg 0..3 (N, E, S, W) of the next move
    moves_done: np.ndarray  # (B, N) moves already consumed in that leg
    waypoint: np.ndarray  # (B, N, 2) current waypoint, m (the resume waypoint while away from the spiral)
    return_pos: np.ndarray  # (B, N, 2) where the last find was made, m
    prev_holding: np.ndarray  # (B, N)
    gap: float

    def reset(self, envs) -> None:
        """Back to the start of every spiral in rows ``envs``: the first move out of the nest is consumed."""
        self.mode[envs] = SEARCHING
        self.circuit[envs] = 0
        self.leg[envs] = 0
        self.moves_done[envs] = 0
        self.waypoint[envs] = 0.0
        self.return_pos[envs] = 0.0
        self.prev_holding[envs] = False
        flat = (np.zeros_like(self.mode, dtype=bool))
        flat[envs] = True
        self.advance(np.flatnonzero(flat.reshape(-1)))

    def advance(self, idx: np.ndarray) -> None:
        """Consume the next move for the flat (env * agent) indices ``idx``: waypoint += g * direction."""
        n = self.robot.shape[1]
        circuit, leg, done = (a.reshape(-1) for a in (self.circuit, self.leg, self.moves_done))
        wp = self.waypoint.reshape(-1, 2)
        wp[idx] += self.gap * LEG_DIRECTIONS[leg[idx]]
        done[idx] += 1
        length = leg_length(self.robot.reshape(-1)[idx], n, circuit[idx], leg[idx])
        end = done[idx] >= length
        ended = idx[end]
        done[ended] = 0
        leg[ended] += 1
        wrap = ended[leg[ended] == 4]
        leg[wrap] = 0
        circuit[wrap] += 1

    def restart(self, idx: np.ndarray) -> None:
        """Start the spirals at flat indices ``idx`` again from the nest centre."""
        for a in (self.circuit, self.leg, self.moves_done):
            a.reshape(-1)[idx] = 0
        self.waypoint.reshape(-1, 2)[idx] = 0.0


class DDSA(ScriptedController):
    """The DDSA as an SB3-style model (no parameters to learn).

    :param env: env id, ForagingVecEnv, foraging gym env or ForagingConfig, with ``action_mode="velocity"``.
    :param gap_m: spacing g of adjacent tracks; at most twice the pick-up reach so the swaths leave no gaps
        (reference 0.18 m with a 0.13 m detection radius; ours: 2 x 0.1 m = 0.2 m).
    :param edge_mode: ``"argos"`` (reference rule) or ``"clean"`` (ideal lattice, moves outside skipped).
    :param hit_radius_m: a waypoint this close counts as reached (reference 0.1 m).
    :param return_tolerance_m: arrival radius at the stored find point (reference 0.01 m).
    :param seed: unused by the deterministic DDSA; kept for a uniform constructor.
    """

    algorithm = "DDSA"
    _saved_kwargs = ("gap_m", "edge_mode", "hit_radius_m", "return_tolerance_m")

    def __init__(self, env="ForagingSemiClustered-v0", gap_m: float = 0.18, edge_mode: str = "argos",
                 hit_radius_m: float = 0.1, return_tolerance_m: float = 0.01, seed: int | None = None):
        super().__init__(env, seed=seed)
        reach = self.config.pickup_radius_m
        self.gap_m = check_range("DDSA", "gap_m", gap_m, 1e-3, 2 * reach,
                                 f"m; at most twice the pick-up reach {reach:g} m so the tracks leave no gaps")
        self.edge_mode = check_choice("DDSA", "edge_mode", edge_mode, EDGE_MODES)
        self.hit_radius_m = check_range("DDSA", "hit_radius_m", hit_radius_m, 1e-3, 1.0, "m")
        self.return_tolerance_m = check_range("DDSA", "return_tolerance_m", return_tolerance_m, 1e-4, 1.0, "m")

    def initial_state(self, n_envs: int, seed: int | None = None) -> DDSAState:
        B, N = int(n_envs), self.n_agents
        state = DDSAState(
            n_envs=B, robot=np.broadcast_to(np.arange(1, N + 1), (B, N)).copy(),
            mode=np.zeros((B, N), np.int8), circuit=np.zeros((B, N), np.int64), leg=np.zeros((B, N), np.int64),
            moves_done=np.zeros((B, N), np.int64), waypoint=np.zeros((B, N, 2)), return_pos=np.zeros((B, N, 2)),
            prev_holding=np.zeros((B, N), bool), gap=self.gap_m)
        state.reset(np.arange(B))
        return state

    def _act(self, obs: np.ndarray, s: DDSAState) -> np.ndarray:
        lay = self.layout
        pos = obs[..., lay.own_pos].astype(np.float64)
        holding = obs[..., lay.own_holding] > 0.5
        picked = holding & ~s.prev_holding
        deposited = ~holding & s.prev_holding
        s.prev_holding = holding

        # a find while searching: remember the spot; the waypoint (and the spiral counters) wait unchanged
        found = picked & (s.mode == SEARCHING)
        s.return_pos[found] = pos[found]
        # any pick-up (also one made on the way back out) sends the robot home; the stored spot stays
        s.mode[picked] = RETURN_TO_NEST
        s.mode[deposited & ~holding] = RETURN_TO_SEARCH
        back = (s.mode == RETURN_TO_SEARCH) & (distance(pos, s.return_pos) < self.return_tolerance_m)
        s.mode[back] = SEARCHING

        self._advance_waypoints(pos, s)

        target = np.where((s.mode == SEARCHING)[..., None], s.waypoint,
                          np.where((s.mode == RETURN_TO_NEST)[..., None], 0.0, s.return_pos))
        return drive_to(pos, target, self.speed)

    def _advance_waypoints(self, pos: np.ndarray, s: DDSAState) -> None:
        """Consume moves while a searching robot is within the hit radius of its waypoint (vectorised)."""
        flat_pos = pos.reshape(-1, 2)
        wp = s.waypoint.reshape(-1, 2)
        searching = (s.mode == SEARCHING).reshape(-1)
        idx = np.flatnonzero(searching & (distance(flat_pos, wp) < self.hit_radius_m))
        limit, g, n = self.wall_limit, self.gap_m, self.n_agents
        for _ in range(_MAX_MOVES_PER_STEP):
            if idx.size == 0:
                return
            s.advance(idx)
            out = ~in_range(wp[idx], limit)
            if self.edge_mode == "argos":
                # reference rule: the out-of-range waypoint becomes the robot's position; the move is used up
                wp[idx[out]] = flat_pos[idx[out]]
                keep = distance(flat_pos[idx], wp[idx]) < self.hit_radius_m
            else:
                # clean: skip moves outside the arena; a spiral whose loops all lie outside starts again
                circuit = s.circuit.reshape(-1)[idx]
                h_prev = s.robot.reshape(-1)[idx] + (circuit - 1) * n
                gone = out & (circuit >= 1) & (h_prev * g > limit)
                s.restart(idx[gone])
                keep = (out & ~gone) | (distance(flat_pos[idx], wp[idx]) < self.hit_radius_m)
            idx = idx[keep]
        raise RuntimeError("DDSA consumed more moves in one step than any spiral in the arena has")
