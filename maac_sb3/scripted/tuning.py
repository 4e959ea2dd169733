"""CPFA's genetic search: an optuna study with ``NSGAIISampler`` as a single-objective GA.

* Genome: the seven CPFAParams within CPFA-ARGoS's GA bounds; generation 0 is drawn as the reference GA
  draws it (p_s, p_r ~ U(0,1); omega ~ U(0, 4 pi); lambda_id ~ Exp(5); lambda_sf, lambda_lp ~ U(0, 20);
  lambda_pd ~ Exp(10)) and enqueued. Later generations come from NSGA-II's elitist selection, uniform
  crossover (reference rate 1.0) and per-gene mutation (reference probability 0.1). Pruner off: a GA only
  counts COMPLETE trials.
* Fitness: mean resources collected over K seeded episodes of ``max_steps`` (1000) steps; the seeds depend on
  the study and the generation only, so every individual of a generation meets the same K layouts. A whole
  batch of trials (default: one population) runs at once in one batched ForagingVecEnv of batch x K worlds.
* Storage: a file path (JournalFileBackend, the multi-process store on one machine), or an RDB URL
  (``sqlite:///ga.db``, ``postgresql://user:pw@host/db`` across machines). Every worker that opens the same
  storage and study name joins the study; each asks only for the trials still missing, so the study ends with
  exactly the requested number of COMPLETE trials, and each returns once the study has them all. A killed
  worker loses only the batch it was running: its RUNNING trials are failed when a worker sees its process
  gone (same host) or its heartbeat older than ``stale_after_s`` (other hosts), and they are run again.
* TensorBoard (torch's SummaryWriter, not optuna-integration): each trial's fitness and parameters and the
  best so far, against the trial number.
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import time
import uuid
from pathlib import Path

import numpy as np
import optuna
from optuna.distributions import FloatDistribution
from optuna.samplers import NSGAIISampler
from optuna.samplers.nsgaii import UniformCrossover
from optuna.trial import TrialState

from mpe_foraging import config_for

from .cpfa import BOUNDS, CPFA, CPFAParams, GAConfig  # noqa: F401  (GAConfig lives beside CPFA, optuna-free)
from ..common.evaluation import run_episodes

WORKER_ATTR, HEARTBEAT_ATTR = "worker", "heartbeat"
CLAIM_GRACE_S = 20.0  # a RUNNING trial without a worker label older than this is an orphan
POLL_S = 2.0  # how often a worker that waits for the others' trials looks again
DISTRIBUTIONS = {name: FloatDistribution(low, high) for name, (low, high, _) in BOUNDS.items()}


def reference_initial_draws(rng: np.random.Generator, n: int) -> list[dict]:
    """``n`` genomes drawn as HM15 / CPFA-ARGoS initialise their population, clipped to the GA bounds."""
    draws = {
        "p_s": rng.uniform(0, 1, n), "p_r": rng.uniform(0, 1, n), "omega": rng.uniform(0, 4 * math.pi, n),
        "lambda_id": rng.exponential(1 / 5, n), "lambda_sf": rng.uniform(0, 20, n),
        "lambda_lp": rng.uniform(0, 20, n), "lambda_pd": rng.exponential(1 / 10, n),
    }
    return [{k: float(np.clip(v[i], BOUNDS[k][0], BOUNDS[k][1])) for k, v in draws.items()} for i in range(n)]


# --- storage ----------------------------------------------------------------------------------------
def open_storage(storage, retries: int = 6):
    """An optuna storage: None (in memory), a storage object, an RDB URL, or a journal file path."""
    if storage is None or isinstance(storage, optuna.storages.BaseStorage):
        return storage
    text = os.fspath(storage)
    if "://" not in text:
        from optuna.storages.journal import JournalFileBackend

        Path(text).parent.mkdir(parents=True, exist_ok=True)
        return optuna.storages.JournalStorage(JournalFileBackend(text))
    import sqlalchemy.exc

    text = _with_installed_postgres_driver(text)
    for attempt in range(retries):
        try:
            return optuna.storages.RDBStorage(text)
        except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.OperationalError, sqlalchemy.exc.ProgrammingError) as err:
            # P6: workers creating one new database's schema at once race on it (sqlite: a locked or
            # half-written file; PostgreSQL: "relation ... already exists"); the loser retries
            schema_race = not isinstance(err, sqlalchemy.exc.ProgrammingError) or "already exists" in str(err)
            if attempt == retries - 1 or not schema_race:
                raise
            time.sleep(0.3 * (attempt + 1))


def _with_installed_postgres_driver(url: str) -> str:
    """``postgresql://`` means psycopg 3 to SQLAlchemy 2.1; use psycopg2 (our ``tune`` extra) if that is what exists."""
    if not url.startswith("postgresql://"):
        return url
    import importlib.util

    if importlib.util.find_spec("psycopg") is None and importlib.util.find_spec("psycopg2") is not None:
        return "postgresql+psycopg2://" + url[len("postgresql://"):]
    return url


def create_study(storage, name: str, sampler, retries: int = 6) -> optuna.Study:
    """Create or join the maximising study ``name`` in ``storage`` (workers creating it at once retry)."""
    import sqlalchemy.exc

    for attempt in range(retries):
        try:
            return optuna.create_study(storage=storage, study_name=name, direction="maximize", sampler=sampler,
                                       pruner=optuna.pruners.NopPruner(), load_if_exists=True)
        except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.OperationalError):
            if attempt == retries - 1:
                raise
            time.sleep(0.3 * (attempt + 1))


# --- workers and stale trials -----------------------------------------------------------------------
class Worker:
    """Who runs a trial: host, pid and a per-call id, recorded on each trial it asks for."""

    def __init__(self):
        self.host, self.pid, self.id = socket.gethostname(), os.getpid(), uuid.uuid4().hex

    def as_attr(self) -> dict:
        return {"host": self.host, "pid": self.pid, "id": self.id}

    def owns_dead(self, other: dict | None) -> bool | None:
        """True/False when we can tell from here whether that worker is gone; None when it is elsewhere."""
        if not isinstance(other, dict) or other.get("host") != self.host:
            return None
        if other.get("id") == self.id:
            return False
        pid = other.get("pid")
        if pid == self.pid:  # an earlier, interrupted call in this very process
            return True
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            return True
        except (PermissionError, TypeError, ValueError):
            return False
        return False


def fail_stale_trials(study: optuna.Study, worker: Worker, stale_after_s: float) -> list[int]:
    """Fail RUNNING trials whose worker is gone; returns their numbers."""
    now, failed = time.time(), []
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        owner = t.user_attrs.get(WORKER_ATTR)
        dead = worker.owns_dead(owner)
        if dead is None and owner is None:
            # asked for but never labelled: its worker died between ask and label (a matter of ms)
            start = t.datetime_start.timestamp() if t.datetime_start is not None else now
            dead = now - start > CLAIM_GRACE_S
        elif dead is None:
            beat = t.user_attrs.get(HEARTBEAT_ATTR)
            dead = beat is not None and now - float(beat) > stale_after_s
        if dead:
            try:
                study.tell(t.number, state=TrialState.FAIL)
                failed.append(t.number)
            except (RuntimeError, ValueError):  # another worker failed it first
                pass
    return failed


def _count(study: optuna.Study) -> tuple[int, int]:
    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING))
    complete = sum(t.state == TrialState.COMPLETE for t in trials)
    return complete, len(trials) - complete


# --- the search -------------------------------------------------------------------------------------
class TrialLogger:
    """TensorBoard scalars per trial through torch's SummaryWriter (no tensorflow needed)."""

    def __init__(self, log_dir: str | None, name: str):
        self.writer = None
        if log_dir is not None:
            from stable_baselines3.common.utils import get_latest_run_id
            from torch.utils.tensorboard import SummaryWriter

            run = get_latest_run_id(log_dir, name) + 1
            self.writer = SummaryWriter(os.path.join(log_dir, f"{name}_{run}"))

    def trial(self, number: int, value: float, params: dict, generation: int, best: float,
              metrics: dict[str, float] | None = None) -> None:
        if self.writer is None:
            return
        for k, v in (metrics or {}).items():  # the foraging/* tags every algorithm logs
            self.writer.add_scalar(k, v, number)
        self.writer.add_scalar("ga/fitness", value, number)
        self.writer.add_scalar("ga/best_so_far", best, number)
        self.writer.add_scalar("ga/generation", generation, number)
        for k, v in params.items():
            self.writer.add_scalar(f"params/{k}", v, number)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.flush()
            self.writer.close()


def episode_seeds(study_seed: int, generation: int, k: int) -> np.ndarray:
    """The K world seeds every individual of ``generation`` is evaluated on."""
    return np.random.SeedSequence([study_seed, generation]).generate_state(k, dtype=np.uint32).astype(np.int64)


def tune(model: CPFA, n_trials: int, tb_log_name: str = "CPFA", stale_after_s: float = 600.0,
         progress_bar: bool = False) -> optuna.Study:
    """Run (or join, or resume) the study until it holds ``n_trials`` COMPLETE trials; returns it."""
    ga = model.ga
    if not optuna.logging.get_verbosity() < optuna.logging.INFO and model.verbose < 2:
        optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = open_storage(model.storage)
    sampler = NSGAIISampler(population_size=ga.population_size, crossover=UniformCrossover(ga.swapping_prob),
                            crossover_prob=ga.crossover_prob, mutation_prob=ga.mutation_prob, seed=model.seed)
    study = create_study(storage, model.study_name, sampler)
    if "episode_seed" not in study.user_attrs:
        seed = model.seed if model.seed is not None else int(np.random.SeedSequence().generate_state(1)[0])
        study.set_user_attr("episode_seed", int(seed))
    if not study.user_attrs.get("initial_population") and not study.get_trials(deepcopy=False):
        study.set_user_attr("initial_population", True)
        for genome in reference_initial_draws(np.random.default_rng(model.seed), ga.population_size):
            study.enqueue_trial(genome)
    worker, log = Worker(), TrialLogger(model.tensorboard_log, tb_log_name)
    bar = None
    if progress_bar:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_trials, initial=_count(study)[0], desc="CPFA GA trials")
    try:
        while True:
            fail_stale_trials(study, worker, stale_after_s)
            complete, running = _count(study)
            free = n_trials - complete - running
            if complete >= n_trials:
                break
            if free <= 0:  # the rest is running elsewhere: wait for it, or for it to turn out stale
                time.sleep(POLL_S)
                continue
            trials = _claim(study, sampler, worker, min(free, ga.batch), n_trials)
            if trials:
                _evaluate_batch(model, study, trials, log)
            if bar is not None:
                bar.n = _count(study)[0]
                bar.refresh()
    finally:
        log.close()
        if bar is not None:
            bar.close()
    return study


def _claim(study: optuna.Study, sampler: NSGAIISampler, worker: Worker, n: int,
           n_trials: int) -> list[tuple[optuna.Trial, int]]:
    """Ask for ``n`` trials; fail at once any that another worker's concurrent claims made surplus.

    Returns the kept trials with their NSGA-II generation.
    """
    trials = [study.ask(DISTRIBUTIONS) for _ in range(n)]
    for t in trials:
        t.set_user_attr(WORKER_ATTR, worker.as_attr())
        t.set_user_attr(HEARTBEAT_ATTR, time.time())
    frozen = {t.number: t for t in study.get_trials(deepcopy=False,
                                                    states=(TrialState.COMPLETE, TrialState.RUNNING))}
    rank = {num: i for i, num in enumerate(sorted(frozen))}
    kept = []
    for t in trials:
        if rank.get(t.number, 0) >= n_trials:
            t.set_user_attr("surplus", True)
            study.tell(t, state=TrialState.FAIL)
        else:
            # enqueued (generation-0) trials skip the sampler's relative step, so ask it for their generation
            kept.append((t, int(sampler.get_trial_generation(study, frozen[t.number]))))
    return kept


def _evaluate_batch(model: CPFA, study: optuna.Study, claimed: list[tuple[optuna.Trial, int]],
                    log: TrialLogger) -> None:
    k = model.ga.n_eval_episodes
    study_seed = int(study.user_attrs["episode_seed"])
    trials, generations = [t for t, _ in claimed], [g for _, g in claimed]
    seeds = np.concatenate([episode_seeds(study_seed, g, k) for g in generations])
    params = [CPFAParams.from_dict(t.params) for t in trials for _ in range(k)]
    rng_seed = int(np.random.SeedSequence([study_seed, trials[0].number]).generate_state(1)[0])
    state = model.initial_state(len(seeds), seed=rng_seed, params=params)

    def heartbeat(step: int) -> None:
        if step % 500 == 0:
            now = time.time()
            for t in trials:
                t.set_user_attr(HEARTBEAT_ATTR, now)

    res = run_episodes(model, seeds, state=state, on_progress=heartbeat)
    per_trial = res.collected.reshape(len(trials), k)

    def trial_metrics(i: int) -> dict[str, float]:
        rows = slice(i * k, (i + 1) * k)
        out = {f"foraging/collected_at_{c}": float(res.collected_at[rows, j].mean())
               for j, c in enumerate(res.checkpoints)}
        out.update({f"foraging/{name}": float(getattr(res, name)[rows].mean())
                    for name in ("collected", "agent_collisions", "block_collisions", "pickups")})
        return out

    for i, (t, g, collected) in enumerate(zip(trials, generations, per_trial)):
        value = float(collected.mean())
        t.set_user_attr("collected", [int(c) for c in collected])
        t.set_user_attr("seeds", [int(x) for x in seeds[i * k:(i + 1) * k]])
        study.tell(t, value)
        log.trial(t.number, value, t.params, g, study.best_value, trial_metrics(i))
    if model.verbose >= 1:
        print(f"CPFA GA: generation {generations[0]}..{generations[-1]}, trials {trials[0].number}.."
              f"{trials[-1].number}: mean {per_trial.mean():.1f}, best so far {study.best_value:.1f}", flush=True)


def n_trials_for(model: CPFA, total_timesteps: int) -> int:
    """Trials that ``total_timesteps`` env steps buy: each trial costs K episodes of max_steps."""
    per_trial = model.ga.n_eval_episodes * model.config.max_steps
    return max(1, math.ceil(int(total_timesteps) / per_trial))


def fit(model: CPFA, total_timesteps: int, tb_log_name: str = "CPFA", progress_bar: bool = False) -> optuna.Study:
    """``CPFA.learn``: tune for the trials ``total_timesteps`` buy; the best trial's parameters become the model's,
    its ``num_timesteps`` the env steps of the study's COMPLETE trials. Returns the study (also ``model.study``)."""
    model.study = tune(model, n_trials_for(model, total_timesteps), tb_log_name=tb_log_name,
                       progress_bar=progress_bar)
    model.params = CPFAParams.from_dict(model.study.best_trial.params)
    complete = len(model.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    model.num_timesteps = complete * model.ga.n_eval_episodes * model.config.max_steps
    return model.study


def main(argv=None) -> None:
    """One GA worker: ``python -m maac_sb3.scripted.tuning --storage ga.log --n-trials 1000``."""
    p = argparse.ArgumentParser(description=main.__doc__)
    p.add_argument("--env", default="ForagingSemiClustered-v0")
    p.add_argument("--storage", required=True, help="journal file path, sqlite:///x.db or postgresql://...")
    p.add_argument("--study-name", default=None)
    p.add_argument("--n-trials", type=int, default=None, help="COMPLETE trials the study should hold "
                   "(default: population x 20 generations)")
    p.add_argument("--population", type=int, default=50)
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--batch", type=int, default=None, help="trials evaluated together (default: population)")
    p.add_argument("--max-steps", type=int, default=1000)
    p.add_argument("--seed", type=int, default=None, help="give each worker its own seed")
    p.add_argument("-tb", "--tensorboard-log", default=None)
    p.add_argument("--save", default=None, help="write the best model here (zip)")
    p.add_argument("-v", "--verbose", type=int, default=1)
    a = p.parse_args(argv)
    config = config_for(a.env, action_mode="velocity", max_steps=a.max_steps)
    model = CPFA(config, population_size=a.population, n_eval_episodes=a.episodes, storage=a.storage,
                 study_name=a.study_name, trials_per_batch=a.batch, seed=a.seed,
                 tensorboard_log=a.tensorboard_log, verbose=a.verbose)
    n = a.n_trials or a.population * 20
    model.learn(n * a.episodes * a.max_steps)
    if a.save:
        model.save(a.save)


if __name__ == "__main__":
    main()
