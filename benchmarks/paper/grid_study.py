"""The training-world grid as an optuna study, so that one command spreads its rows over many machines.

    python benchmarks/paper/ablations.py --study runs/grid.journal                      # every grid row
    python benchmarks/paper/ablations.py --study postgresql://u:pw@host/db --train n48_s1 n48_s2 n48_mid

Each row is one trial (its parameter ``row``; the trial's value is the row's best validation score). Every worker
that opens the same storage and study name (``--study-name``, default ``maac_grid``) takes the first row of its list
that no trial holds (COMPLETE, RUNNING or claimed), trains it with the documented command (resuming its run folder
if it is there), records the best validation score and takes the next, until none is left. So on one machine the
rows run one after another; on a cluster that shares one database (and one filesystem for runs/, where
``ablations.py --grid-only`` reads the checkpoints) each machine trains a different row. Storage as the CPFA
search takes it (maac_sb3/scripted/tuning.py): a journal file (one machine) or an RDB URL. A killed worker's row
is run again: its trial is failed when a worker on the same host sees its process gone, or when its heartbeat
(renewed every minute while it trains) is older than ``stale_after_s``. A row whose training fails fails its
trial and stops that worker.
"""

from __future__ import annotations

import time
from typing import Callable

import optuna
from optuna.distributions import CategoricalDistribution
from optuna.trial import TrialState

from maac_sb3.scripted.tuning import HEARTBEAT_ATTR, WORKER_ATTR, Worker, create_study, fail_stale_trials, open_storage

ROW = "row"
STUDY_NAME = "maac_grid"
HOLDING = (TrialState.COMPLETE, TrialState.RUNNING, TrialState.WAITING)


def trial_row(t: optuna.trial.FrozenTrial) -> str | None:
    """The row a trial trains: its parameter, or for a claimed (WAITING) trial the row it was enqueued with."""
    return t.params.get(ROW, t.system_attrs.get("fixed_params", {}).get(ROW))


def held_rows(study: optuna.Study) -> set[str]:
    """Rows some trial holds: finished, being trained, or claimed."""
    return {trial_row(t) for t in study.get_trials(deepcopy=False, states=HOLDING)}


def claim(study: optuna.Study, rows: list[str], worker: Worker, choices: list[str]) -> tuple[optuna.Trial, str] | None:
    """A trial for the first of ``rows`` no trial holds (or for a row claimed and not yet taken), labelled with
    ``worker``; None when every row is held. Two workers that claim the same row at once both get a trial for it:
    the later one fails its own and looks again."""
    while True:
        free = [r for r in rows if r not in held_rows(study)]
        waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
        if not free and not waiting:
            return None
        if not waiting:
            study.enqueue_trial({ROW: free[0]})
        # pops the oldest claim: ours, a rival's, or one whose worker died between claiming and asking
        trial = study.ask({ROW: CategoricalDistribution(choices)})
        trial.set_user_attr(WORKER_ATTR, worker.as_attr())
        trial.set_user_attr(HEARTBEAT_ATTR, time.time())
        row = trial.params[ROW]
        rivals = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING))
                  if trial_row(t) == row and t.number < trial.number]
        if not rivals:
            return trial, row
        study.tell(trial, state=TrialState.FAIL)


def work(storage, rows: list[str], train: Callable[[str, Callable[[], None]], float | None],
         study_name: str = STUDY_NAME, stale_after_s: float = 600.0, choices: list[str] | None = None) -> list[str]:
    """Train rows of the study until none is left; returns the rows this worker trained. ``train(row, heartbeat)``
    trains one row (calling ``heartbeat`` now and then) and returns its trial's value (None: no score, the trial
    fails). ``choices``: every row any worker of the study may name (the parameter's one distribution; default
    ``rows``), so that workers can be given different rows."""
    choices = sorted(set(choices or rows) | set(rows))
    study = create_study(open_storage(storage), study_name, optuna.samplers.RandomSampler())
    worker, trained = Worker(), []
    while True:
        fail_stale_trials(study, worker, stale_after_s)
        got = claim(study, rows, worker, choices)
        if got is None:
            return trained
        trial, row = got
        print(f"grid study {study_name}: trial {trial.number} trains {row}", flush=True)
        try:
            value = train(row, lambda: trial.set_user_attr(HEARTBEAT_ATTR, time.time()))
        except BaseException:
            study.tell(trial, state=TrialState.FAIL)
            raise
        if value is None:
            study.tell(trial, state=TrialState.FAIL)
            raise SystemExit(f"grid study {study_name}: {row} left no validation score")
        study.tell(trial, value)
        trained.append(row)
