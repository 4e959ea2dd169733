"""The CPFA GA: generations and seeds, TensorBoard, resume after a kill, shared storages (journal, PostgreSQL)."""

import os
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import optuna
import pytest
from optuna.trial import TrialState

from maac_sb3.scripted import CPFA, CPFAParams
from maac_sb3.scripted.cpfa import BOUNDS
from maac_sb3.scripted.tuning import open_storage, reference_initial_draws

from .helpers import velocity_config

POSTGRES_ENV = "MAAC_SB3_TEST_POSTGRES_URL"
TINY = dict(population=4, episodes=2, max_steps=40)


def tiny_model(storage, name, seed=0, max_steps=TINY["max_steps"], **kw):
    config = velocity_config("ForagingSemiClustered-v0", max_steps=max_steps)
    return CPFA(config, population_size=TINY["population"], n_eval_episodes=TINY["episodes"], storage=storage,
                study_name=name, seed=seed, **kw)


def timesteps(n_trials):
    return n_trials * TINY["episodes"] * TINY["max_steps"]


def worker(storage, name, n_trials, seed, batch=2, max_steps=TINY["max_steps"]):
    """A GA worker in its own process, as users start them."""
    cmd = [sys.executable, "-m", "maac_sb3.scripted.tuning", "--storage", storage, "--study-name", name,
           "--n-trials", str(n_trials), "--population", str(TINY["population"]), "--episodes",
           str(TINY["episodes"]), "--max-steps", str(max_steps), "--batch", str(batch), "--seed", str(seed),
           "-v", "0"]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def complete(study):
    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def test_cpfa_initial_draws_follow_the_reference_ga():
    draws = reference_initial_draws(np.random.default_rng(0), 4000)
    for name, (low, high, _) in BOUNDS.items():
        values = np.array([d[name] for d in draws])
        assert low <= values.min() and values.max() <= high
    mean = {k: np.mean([d[k] for d in draws]) for k in ("p_s", "omega", "lambda_id", "lambda_sf", "lambda_pd")}
    assert mean["p_s"] == pytest.approx(0.5, abs=0.03) and mean["omega"] == pytest.approx(2 * np.pi, abs=0.3)
    assert mean["lambda_id"] == pytest.approx(0.2, abs=0.02) and mean["lambda_pd"] == pytest.approx(0.1, abs=0.01)
    assert mean["lambda_sf"] == pytest.approx(10, abs=0.5)


def test_cpfa_learn_runs_generations_on_shared_seeds_and_logs(tmp_path):
    model = tiny_model(str(tmp_path / "ga.log"), "gens", tensorboard_log=str(tmp_path / "tb"))
    model.learn(timesteps(12))
    trials = complete(model.study)
    assert len(trials) == 12
    gens = {}
    for t in trials:
        gens.setdefault(t.system_attrs["NSGAIISampler:generation"], []).append(t)
    assert sorted(gens) == [0, 1, 2] and all(len(v) == 4 for v in gens.values())
    for g, ts in gens.items():  # every individual of a generation meets the same layouts
        assert len({tuple(t.user_attrs["seeds"]) for t in ts}) == 1
    assert len({tuple(ts[0].user_attrs["seeds"]) for ts in gens.values()}) == 3
    # generation 0 is the reference GA's draws, enqueued
    first = sorted(gens[0], key=lambda t: t.number)
    assert first[0].params == pytest.approx(reference_initial_draws(np.random.default_rng(0), 4)[0])
    best = max(trials, key=lambda t: t.value)
    assert model.params == CPFAParams.from_dict(best.params)
    assert model.num_timesteps == timesteps(12)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    runs = list((tmp_path / "tb").iterdir())
    assert [r.name for r in runs] == ["CPFA_1"]
    acc = EventAccumulator(str(runs[0]))
    acc.Reload()
    assert {"ga/fitness", "ga/best_so_far", "params/p_s"} <= set(acc.Tags()["scalars"])
    best_curve = [e.value for e in acc.Scalars("ga/best_so_far")]
    assert len(best_curve) == 12 and best_curve == sorted(best_curve) and best_curve[-1] == best.value
    # the best parameters are the saved model
    model.save(tmp_path / "best.zip")
    assert CPFA.load(tmp_path / "best.zip").params == model.params


@pytest.mark.slow
def test_cpfa_study_killed_mid_run_resumes_without_losses_or_duplicates(tmp_path):
    storage, name = str(tmp_path / "ga.log"), "resume"
    proc = worker(storage, name, n_trials=40, seed=0, batch=2, max_steps=150)
    study = None
    deadline = time.time() + 60
    while time.time() < deadline:
        time.sleep(0.2)
        if study is None and os.path.exists(storage):
            try:
                study = optuna.load_study(study_name=name, storage=open_storage(storage))
            except KeyError:  # the worker has not created it yet
                continue
        if study is not None:
            if len(complete(study)) >= 4 and study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
                break
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert study is not None, proc.stdout.read()
    before = {t.number: (t.value, t.params) for t in complete(study)}
    running = [t.number for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))]
    assert 4 <= len(before) < 40 and running, "the kill did not land mid-run"

    model = tiny_model(storage, name, seed=1, max_steps=150)
    model.learn(40 * TINY["episodes"] * 150)
    study = optuna.load_study(study_name=name, storage=open_storage(storage))
    after = {t.number: (t.value, t.params) for t in complete(study)}
    assert len(after) == 40, "the study should end with exactly the requested trials"
    assert all(after[n] == before[n] for n in before), "a finished trial was lost or changed"
    states = {t.number: t.state for t in study.get_trials(deepcopy=False)}
    assert all(states[n] == TrialState.FAIL for n in running), "the killed batch is failed, not left running"


def _two_workers(storage, name):
    procs = [worker(storage, name, n_trials=16, seed=s, batch=2) for s in (11, 12)]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    study = optuna.load_study(study_name=name, storage=open_storage(storage))
    trials = complete(study)
    assert len(trials) == 16 and len({t.number for t in trials}) == 16
    assert study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)) == []
    workers = {t.user_attrs["worker"]["pid"] for t in trials}
    assert workers <= {p.pid for p in procs}
    return workers


def test_cpfa_two_workers_share_one_journal_study(tmp_path):
    _two_workers(str(tmp_path / "shared.log"), "shared")


def postgres_url():
    url = os.environ.get(POSTGRES_ENV)
    if not url:
        if os.environ.get("CI"):
            pytest.fail(f"{POSTGRES_ENV} is not set in CI: .ci/run must start PostgreSQL and export it")
        pytest.skip(f"no PostgreSQL server: set {POSTGRES_ENV}=postgresql://user:pw@127.0.0.1/db to run this")
    return url


def test_cpfa_two_workers_share_one_postgres_study():
    url = postgres_url()
    import sqlalchemy

    from maac_sb3.scripted.tuning import _with_installed_postgres_driver

    engine = sqlalchemy.create_engine(_with_installed_postgres_driver(url))
    with engine.connect() as conn:  # fails loudly if the server is not there
        conn.execute(sqlalchemy.text("select 1"))
    _two_workers(url, f"shared-{uuid.uuid4().hex[:8]}")
