"""CPFA: the Central Place Foraging Algorithm (Hecker & Moses 2015), adapted to our world.

Four states per robot (docs/reference.md §3.1), one decision per env step:

* DEPARTING: drive to the target. Uninformed (a random point on the forage-range boundary): each step start
  searching with probability p_s; on reaching the point draw a new one. Informed (a remembered site or a
  pheromone): drive all the way, then search.
* SEARCHING: each step give up with probability p_r (go home empty, no site fidelity next time); otherwise
  one correlated-random-walk step of the full speed cap, turning by N(0, omega) when uninformed and by
  N(0, omega + (4 pi - omega) exp(-lambda_id t)) when informed (t = informed steps so far). A step target
  outside the forage range is replaced by standing still and turning 37.5 deg right (ARGoS's rule).
* SURVEYING: after a find (the world's pick-up: the holding flag rises, in any state) count the resources
  within 0.283 m in the observation, k = 1 + that count, stand still for ``survey_steps``.
* RETURNING: drive to the nest. On arrival (the world's deposit, or the nest disc when empty) lay a pheromone
  at the find with probability F(k; lambda_lp), return to the find with probability F(k; lambda_sf)
  (F = Poisson CDF), else follow a pheromone chosen in proportion to its weight, else depart uninformed.

Pheromone weights decay as exp(-lambda_pd t) with t in seconds of the reference's clock, one env step
standing for one 0.5 s decision tick; a waypoint is gone once its weight is <= 0.001. The pheromone list is
shared by the swarm of one env.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .base import (WALL_TURN_RAD, ParameterError, ScriptedController, check_range, distance, drive_to,
                   heading_vector, in_range)

DEPARTING, SEARCHING, SURVEYING, RETURNING = 0, 1, 2, 3
MODE_NAMES = ("DEPARTING", "SEARCHING", "SURVEYING", "RETURNING")
#: one env step stands for one reference decision tick of 0.5 s (iAnt-Sim's tick; ARGoS gates to 0.5 s)
DECISION_PERIOD_S = 0.5
#: a pheromone waypoint is removed once its weight is <= this (Pheromone.cpp)
PHEROMONE_FLOOR = 0.001
FOUR_PI = 4 * math.pi


@dataclass(frozen=True)
class CPFAParams:
    """The seven evolved CPFA parameters (genome order of CPFA-ARGoS), validated against the GA bounds.

    :param p_s: probability per decision of starting to search while departing uninformed, in [0, 1]
    :param p_r: probability per search decision of giving up and returning, in [0, 1]
    :param omega: std of the uninformed turning angle in radians, in [0, 4 pi]
    :param lambda_id: decay rate of the informed-search turning std, per informed step, in [0, 20]
    :param lambda_sf: Poisson rate for returning to the last find (site fidelity), in [0, 20]
    :param lambda_lp: Poisson rate for laying a pheromone waypoint, in [0, 20]
    :param lambda_pd: pheromone decay rate per second (0.5 s per env step), in [0, 20]
    """

    p_s: float
    p_r: float
    omega: float
    lambda_id: float
    lambda_sf: float
    lambda_lp: float
    lambda_pd: float

    def __post_init__(self) -> None:
        for f in fields(self):
            low, high, unit = BOUNDS[f.name]
            object.__setattr__(self, f.name, check_range("CPFAParams", f.name, getattr(self, f.name), low, high, unit))

    @classmethod
    def from_dict(cls, d: dict) -> "CPFAParams":
        names = [f.name for f in fields(cls)]
        unknown, missing = sorted(set(d) - set(names)), [n for n in names if n not in d]
        if unknown or missing:
            raise ParameterError(f"CPFAParams needs exactly the fields {', '.join(names)}"
                                 + (f"; unknown: {', '.join(unknown)}" if unknown else "")
                                 + (f"; missing: {', '.join(missing)}" if missing else ""))
        return cls(**d)

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_degrees(cls, p_s, p_r, omega_deg, lambda_id, lambda_sf, lambda_lp, lambda_pd) -> "CPFAParams":
        """Build from an ARGoS XML row (omega in degrees there)."""
        return cls(p_s, p_r, math.radians(omega_deg), lambda_id, lambda_sf, lambda_lp, lambda_pd)


#: GA bounds of CPFA-ARGoS's evolver (docs/baselines.md, the genetic search): (low, high, unit)
BOUNDS = {
    "p_s": (0.0, 1.0, "probability per decision"),
    "p_r": (0.0, 1.0, "probability per decision"),
    "omega": (0.0, FOUR_PI, "radians"),
    "lambda_id": (0.0, 20.0, "per informed search step"),
    "lambda_sf": (0.0, 20.0, "Poisson rate"),
    "lambda_lp": (0.0, 20.0, "Poisson rate"),
    "lambda_pd": (0.0, 20.0, "per second"),
}

#: published parameter sets (docs/baselines.md, CPFA): iAnt-ARGoS per-distribution sets and the FH16 baseline
PRESETS = {
    "iant_random": CPFAParams.from_degrees(0.51964, 8.163e-5, 11.034, 0.37008, 7.7985, 10.791, 0.15932),
    "iant_clustered": CPFAParams.from_degrees(0.20415, 9.406e-4, 12.996, 0.24979, 2.5118, 2.2442, 0.038218),
    "iant_power_law": CPFAParams.from_degrees(0.50444, 9.319e-4, 13.274, 0.28388, 4.2694, 3.7498, 0.033607),
    "fh16": CPFAParams.from_degrees(0.504, 0.001, 7.0, 0.28, 4.27, 3.75, 0.03),
}
#: the iAnt-ARGoS set evolved for each of our layouts
LAYOUT_PRESETS = {"random": "iant_random", "clustered": "iant_clustered", "semi_clustered": "iant_power_law"}


@dataclass(frozen=True)
class GAConfig:
    """The GA's knobs, validated (defaults: HM15's operators, CPFA-ARGoS's population of 50).

    The search itself, and optuna, are in :mod:`maac_sb3.scripted.tuning`, which ``CPFA.learn`` loads.
    """

    population_size: int = 50
    n_eval_episodes: int = 8  # HM15: 8 evaluations per individual per generation
    crossover_prob: float = 1.0  # HM15: uniform crossover at rate 1.0
    mutation_prob: float = 0.1  # HM15: each gene mutates with probability 0.1
    swapping_prob: float = 0.5  # uniform crossover: each gene from either parent with probability 1/2
    trials_per_batch: int | None = None  # trials evaluated together; None: one population

    def __post_init__(self) -> None:
        for name, low in (("population_size", 2), ("n_eval_episodes", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= 100_000:
                raise ParameterError(f"CPFA.{name}={value!r} is not allowed: an integer in [{low}, 100000]")
        for name in ("crossover_prob", "mutation_prob", "swapping_prob"):
            check_range("CPFA", name, getattr(self, name), 0.0, 1.0, "probability")
        b = self.trials_per_batch
        if b is not None and (isinstance(b, bool) or not isinstance(b, (int, np.integer)) or b < 1):
            raise ParameterError(f"CPFA.trials_per_batch={b!r} is not allowed: None or an integer >= 1")

    @property
    def batch(self) -> int:
        return self.trials_per_batch or self.population_size


def poisson_cdf(k, lam) -> np.ndarray:
    """F(k; lambda) = exp(-lambda) * sum_{i=0..floor(k)} lambda^i / i!  (arrays broadcast; k >= 0)."""
    k = np.floor(np.asarray(k, dtype=np.float64))
    lam = np.asarray(lam, dtype=np.float64)
    kmax = int(k.max()) if k.size else 0
    term = np.ones(np.broadcast(k, lam).shape)
    total = term.copy()
    for i in range(1, kmax + 1):
        term = term * lam / i
        total = total + np.where(k >= i, term, 0.0)
    return np.exp(-lam) * total


def pheromone_weight(age_steps, lambda_pd) -> np.ndarray:
    """Weight exp(-lambda_pd * t) of a waypoint laid ``age_steps`` env steps ago (t = age * 0.5 s)."""
    return np.exp(-np.asarray(lambda_pd) * DECISION_PERIOD_S * np.asarray(age_steps))


def resolve_params(params) -> CPFAParams:
    if isinstance(params, CPFAParams):
        return params
    if isinstance(params, str):
        if params not in PRESETS:
            raise ParameterError(f"CPFA params={params!r} is not allowed: a CPFAParams, a dict of its fields, "
                                 f"'layout' or one of the presets {', '.join(PRESETS)}")
        return PRESETS[params]
    if isinstance(params, dict):
        return CPFAParams.from_dict(params)
    raise ParameterError(f"CPFA params={params!r} is not allowed: a CPFAParams, a dict, 'layout' or a preset name")


@dataclass
class CPFAState:
    """CPFA's memory over (n_envs, n_agents) plus the swarm's pheromone list per env.

    The seven parameters travel with the state, one set per env (shape (B, 1)), so that one batched call
    evaluates a whole GA population; ``reset`` leaves them alone.
    """

    n_envs: int
    rng: np.random.Generator
    params: dict  # name -> (B, 1) float array
    mode: np.ndarray  # (B, N)
    informed: np.ndarray  # (B, N) bool
    target: np.ndarray  # (B, N, 2) m
    heading: np.ndarray  # (B, N) rad, the direction of the last commanded move
    search_t: np.ndarray  # (B, N) informed search steps since the search began
    site: np.ndarray  # (B, N, 2) where the last resource was picked up (site fidelity), m
    update_fidelity: np.ndarray  # (B, N) bool: the last trip found food
    density: np.ndarray  # (B, N) k = 1 + resources within the survey radius at the last find
    survey_left: np.ndarray  # (B, N) survey steps still to stand
    prev_holding: np.ndarray  # (B, N) bool
    step: np.ndarray  # (B,) decisions since the episode began
    pher_pos: np.ndarray  # (B, M, 2) pheromone waypoints, m
    pher_laid: np.ndarray  # (B, M) step at which each was laid
    pher_active: np.ndarray  # (B, M) bool
    wall_limit: float

    def reset(self, envs) -> None:
        """Episode start for rows ``envs``: every robot departs uninformed to a random boundary point."""
        envs = np.atleast_1d(np.asarray(envs))
        n = self.mode.shape[1]
        self.mode[envs] = DEPARTING
        self.informed[envs] = False
        self.target[envs] = random_boundary_points(self.rng, (envs.size, n), self.wall_limit)
        self.heading[envs] = self.rng.uniform(-math.pi, math.pi, (envs.size, n))
        self.search_t[envs] = 0
        self.site[envs] = 0.0
        self.update_fidelity[envs] = False
        self.density[envs] = 0
        self.survey_left[envs] = 0
        self.prev_holding[envs] = False
        self.step[envs] = 0
        self.pher_active[envs] = False


def random_boundary_points(rng: np.random.Generator, shape, limit: float) -> np.ndarray:
    """Uniform points on the boundary of [-limit, limit]^2: a wall with probability 1/4, then uniform along it."""
    wall = rng.integers(0, 4, shape)
    along = rng.uniform(-limit, limit, shape)
    side = np.where(wall % 2 == 0, limit, -limit)
    x = np.where(wall < 2, side, along)
    y = np.where(wall < 2, along, side)
    return np.stack([x, y], -1)


class CPFA(ScriptedController):
    """The CPFA as an SB3-style model; ``learn`` tunes its seven parameters with an optuna genetic search.

    :param env: env id, ForagingVecEnv, foraging gym env or ForagingConfig, with ``action_mode="velocity"``.
    :param params: a CPFAParams, a dict of its fields, a preset name (``PRESETS``) or ``"layout"`` for the
        iAnt-ARGoS set evolved for the env's layout. Default: ``"fh16"``, the set FH16 used on every layout.
    :param survey_steps: steps a robot stands surveying after a find (iAnt-Sim's 9-tick delay).
    :param arrive_m: arrival radius at travel targets (ARGoS TargetDistanceTolerance 0.05 m).
    :param density_radius_m: survey radius for k (CPFA-ARGoS 0.283 m).
    :param seed: seeds the controller's random draws (and the GA).
    :param population_size, n_eval_episodes, crossover_prob, mutation_prob, swapping_prob, storage,
        study_name, trials_per_batch, tensorboard_log, verbose: the genetic search, see
        :func:`maac_sb3.scripted.tuning.tune`.
    """

    algorithm = "CPFA"
    _saved_kwargs = ("params", "survey_steps", "arrive_m", "density_radius_m", "population_size",
                     "n_eval_episodes", "crossover_prob", "mutation_prob", "swapping_prob", "study_name")

    def __init__(self, env="ForagingSemiClustered-v0", params="fh16", survey_steps: int = 9,
                 arrive_m: float = 0.05, density_radius_m: float = 0.283, seed: int | None = None,
                 population_size: int = 50, n_eval_episodes: int = 8, crossover_prob: float = 1.0,
                 mutation_prob: float = 0.1, swapping_prob: float = 0.5, storage: str | None = None,
                 study_name: str | None = None, trials_per_batch: int | None = None,
                 tensorboard_log: str | None = None, verbose: int = 0):
        super().__init__(env, seed=seed)
        self.params = resolve_params(LAYOUT_PRESETS[self.config.layout] if params == "layout" else params)
        if (isinstance(survey_steps, bool) or not isinstance(survey_steps, (int, np.integer))
                or not 0 <= survey_steps <= 1000):
            raise ParameterError(f"CPFA.survey_steps={survey_steps!r} is not allowed: an integer in [0, 1000] (steps)")
        self.survey_steps = int(survey_steps)
        self.arrive_m = check_range("CPFA", "arrive_m", arrive_m, 1e-4, 1.0, "m")
        self.density_radius_m = check_range("CPFA", "density_radius_m", density_radius_m, 0.0,
                                            self.config.sensing_radius_m, "m; within the sensing radius")
        self.ga = GAConfig(population_size=population_size, n_eval_episodes=n_eval_episodes,
                           crossover_prob=crossover_prob, mutation_prob=mutation_prob, swapping_prob=swapping_prob,
                           trials_per_batch=trials_per_batch)
        self.population_size, self.n_eval_episodes = self.ga.population_size, self.ga.n_eval_episodes
        self.crossover_prob, self.mutation_prob = self.ga.crossover_prob, self.ga.mutation_prob
        self.swapping_prob = self.ga.swapping_prob
        self.storage = storage
        self.study_name = study_name or f"cpfa-{self.config.layout}"
        self.tensorboard_log = tensorboard_log
        self.verbose = verbose
        self.study = None

    # --- memory --------------------------------------------------------------------------------------
    def initial_state(self, n_envs: int, seed: int | None = None, params=None) -> CPFAState:
        """Fresh memory for ``n_envs`` worlds; ``params`` (a list of CPFAParams, one per env) for a population."""
        B, N, M = int(n_envs), self.n_agents, self.config.n_resources  # one waypoint per deposit at most
        sets = [self.params] * B if params is None else list(params)
        if len(sets) != B:
            raise ParameterError(f"initial_state got {len(sets)} parameter sets for {B} envs")
        arrays = {f.name: np.array([[getattr(p, f.name)] for p in sets]) for f in fields(CPFAParams)}
        state = CPFAState(
            n_envs=B, rng=np.random.default_rng(self._next_seed(seed)), params=arrays,
            mode=np.zeros((B, N), np.int8), informed=np.zeros((B, N), bool), target=np.zeros((B, N, 2)),
            heading=np.zeros((B, N)), search_t=np.zeros((B, N), np.int64), site=np.zeros((B, N, 2)),
            update_fidelity=np.zeros((B, N), bool), density=np.zeros((B, N), np.int64),
            survey_left=np.zeros((B, N), np.int64), prev_holding=np.zeros((B, N), bool),
            step=np.zeros(B, np.int64), pher_pos=np.zeros((B, M, 2)), pher_laid=np.zeros((B, M), np.int64),
            pher_active=np.zeros((B, M), bool), wall_limit=self.wall_limit)
        state.reset(np.arange(B))
        return state

    # --- one decision --------------------------------------------------------------------------------
    def _act(self, obs: np.ndarray, s: CPFAState) -> np.ndarray:
        lay, P, rng = self.layout, s.params, s.rng
        B, N = s.mode.shape
        pos = obs[..., lay.own_pos].astype(np.float64)
        holding = obs[..., lay.own_holding] > 0.5
        picked = holding & ~s.prev_holding
        deposited = s.prev_holding & ~holding
        s.prev_holding = holding
        s.step += 1
        u_switch, u_give_up, u_lay, u_fidelity, u_pick = rng.random((5, B, N))
        turn = rng.standard_normal((B, N))
        action = np.zeros((B, N, 2))

        # 1. a find (the world picked a resource up, whatever the state): survey the neighbourhood
        if picked.any():
            res = lay.sensed_resources(obs)
            near = (res[..., 2] > 0.5) & (np.sqrt(res[..., 0] ** 2 + res[..., 1] ** 2) < self.density_radius_m)
            s.density = np.where(picked, 1 + near.sum(-1), s.density)
            s.site[picked] = pos[picked]
            s.update_fidelity |= picked
            s.mode[picked] = SURVEYING
            s.survey_left[picked] = self.survey_steps

        # 2. at the nest: a deposit, or an empty robot back from giving up
        home = deposited | ((s.mode == RETURNING) & ~holding
                            & (np.sqrt((pos ** 2).sum(-1)) < self.config.deposit_radius_m))
        if home.any():
            self._at_nest(s, home, deposited, pos, u_lay, u_fidelity, u_pick)

        # 3. surveying: stand, then head home
        surveying = s.mode == SURVEYING
        s.survey_left[surveying] -= 1
        done = surveying & (s.survey_left < 0)
        s.mode[done] = RETURNING

        # 4. departing
        departing = s.mode == DEPARTING
        arrived = departing & (distance(pos, s.target) < self.arrive_m)
        start = departing & ((~s.informed & (u_switch < P["p_s"])) | (s.informed & arrived))
        new_point = departing & ~s.informed & arrived & ~start
        if new_point.any():
            s.target[new_point] = random_boundary_points(rng, (int(new_point.sum()),), self.wall_limit)
        s.mode[start] = SEARCHING
        s.search_t[start] = 0

        # 5. searching: give up, or one CRW step (the robots that just started search do not give up yet)
        searching = s.mode == SEARCHING
        give_up = searching & ~start & (u_give_up < P["p_r"])
        s.update_fidelity &= ~give_up
        s.informed &= ~give_up
        s.mode[give_up] = RETURNING
        walking = searching & ~give_up
        omega = P["omega"]
        sigma = np.where(s.informed, omega + (FOUR_PI - omega) * np.exp(-P["lambda_id"] * s.search_t), omega)
        s.search_t += walking & s.informed
        new_heading = s.heading + sigma * turn  # ARGoS wraps the informed turn to +-pi: the same direction
        step = self.speed * heading_vector(new_heading)
        inside = in_range(pos + step, self.wall_limit)
        s.heading = np.where(walking, np.where(inside, new_heading, s.heading - WALL_TURN_RAD), s.heading)
        action = np.where((walking & inside)[..., None], step, action)

        # 6. travelling (departing and returning) drives straight at the target
        s.target[s.mode == RETURNING] = 0.0
        travel = (s.mode == DEPARTING) | (s.mode == RETURNING)
        drive = drive_to(pos, s.target, self.speed)
        action = np.where(travel[..., None], drive, action)
        moving = travel & ((drive ** 2).sum(-1) > 1e-12)
        s.heading = np.where(moving, np.arctan2(drive[..., 1], drive[..., 0]), s.heading)
        return action

    def _at_nest(self, s: CPFAState, home, deposited, pos, u_lay, u_fidelity, u_pick) -> None:
        P = s.params
        k = s.density
        lay = deposited & s.update_fidelity & (u_lay < poisson_cdf(k, P["lambda_lp"]))
        if lay.any():
            self._lay_pheromones(s, lay)
        fidelity = home & s.update_fidelity & (u_fidelity < poisson_cdf(k, P["lambda_sf"]))
        rest = home & ~fidelity
        follow = np.zeros_like(rest)
        if rest.any():
            follow, chosen = self._choose_pheromones(s, rest, u_pick)
            s.target[follow] = chosen[follow]
        s.target[fidelity] = s.site[fidelity]
        boundary = rest & ~follow
        if boundary.any():
            s.target[boundary] = random_boundary_points(s.rng, (int(boundary.sum()),), self.wall_limit)
        s.informed[home] = (fidelity | follow)[home]
        s.mode[home] = DEPARTING

    def _lay_pheromones(self, s: CPFAState, lay) -> None:
        """Add a waypoint at each layer's find, into a free (or expired) slot of its env's list."""
        b_all, n_all = np.nonzero(lay)
        weight = pheromone_weight(s.step[:, None] - s.pher_laid, s.params["lambda_pd"])
        alive = s.pher_active & (weight > PHEROMONE_FLOOR)
        s.pher_active &= alive
        while b_all.size:  # a few rounds at most: one layer per env per round
            envs, first = np.unique(b_all, return_index=True)
            slot = np.argmin(s.pher_active[envs], axis=1)  # first free slot (capacity >= deposits)
            s.pher_pos[envs, slot] = s.site[envs, n_all[first]]
            s.pher_laid[envs, slot] = s.step[envs]
            s.pher_active[envs, slot] = True
            keep = np.ones(b_all.size, bool)
            keep[first] = False
            b_all, n_all = b_all[keep], n_all[keep]

    def _choose_pheromones(self, s: CPFAState, who, u):
        """For robots ``who``: pick a live waypoint of their env with probability proportional to its weight."""
        b, n = np.nonzero(who)
        envs = np.unique(b)
        w = pheromone_weight(s.step[envs, None] - s.pher_laid[envs], s.params["lambda_pd"][envs])
        w = np.where(s.pher_active[envs] & (w > PHEROMONE_FLOOR), w, 0.0)
        s.pher_active[envs] &= w > 0
        row = np.searchsorted(envs, b)
        cum = np.cumsum(w, axis=1)[row]
        total = cum[:, -1]
        has = total > 0
        pick = np.minimum((cum < (u[b, n] * total)[:, None]).sum(1), w.shape[1] - 1)
        follow = np.zeros_like(who)
        follow[b, n] = has
        chosen = np.zeros_like(s.target)
        chosen[b, n] = s.pher_pos[envs[row], pick]
        return follow, chosen

    # --- the genetic search --------------------------------------------------------------------------
    def learn(self, total_timesteps: int, callback=None, log_interval: int = 1, tb_log_name: str = "CPFA",
              reset_num_timesteps: bool = True, progress_bar: bool = False) -> "CPFA":
        """Tune the seven parameters with the optuna GA; the best trial's parameters become the model's.

        The study gets ``ceil(total_timesteps / (n_eval_episodes * max_steps))`` COMPLETE trials in all
        (the default full GA, 50 x 20 generations x 8 episodes x 1000 steps, is ``learn(8_000_000)``).
        Calling ``learn`` again on the same ``storage`` and ``study_name`` resumes or joins that study.
        ``callback``, ``log_interval`` and ``reset_num_timesteps`` are accepted for SB3 compatibility.
        """
        from .tuning import fit  # the GA and optuna load here, not with the controller

        fit(self, total_timesteps, tb_log_name=tb_log_name, progress_bar=progress_bar)
        return self

    def _data(self) -> dict:
        data = super()._data()
        data["params"] = self.params.as_dict()
        return data
