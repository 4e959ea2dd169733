"""The training-world grid as an optuna study, so that one command spreads its rows over many machines.

    python benchmarks/paper/ablations.py --study runs/grid.journal                      # every grid row
    python benchmarks/paper/ablations.py --study postgresql://u:pw@host/db --train n48_s1 n48_s2 n48_mid

Each row is one trial (its parameter ``row``; the trial's value is the row's best validation score). Every worker
that opens the same storage and study name (``--study-name``, default ``maac_grid``) takes the first row of its list
that no trial holds (COMPLETE, RUNNING or claimed), trains it with the documented command (resuming its run folder
if it is there), records the best validation score and takes the next, until none is left. So on one machine the
rows run one after another; on a cluster that shares one database (and one filesystem for runs/, where
``ablations.py --grid-only`` reads the checkpoints) each machine trains a different row. Storage as the CPFA
search takes it (maac_sb3/scripted/tuning.py): a journal file (one machine) or an RDB URL. The row is the trial's
user attribute ``row``, not a parameter, so workers may name different rows and the grid may grow. A killed
worker's row is run again: its trial is failed when a worker on the same host sees its process gone, or when its
heartbeat (renewed every minute while it trains) is older than ``stale_after_s``; a worker whose trial was failed
that way stops its training. A row that goes on from another (``start``) waits until that row has finished. A
row whose training fails fails its trial and stops that worker.
"""

from __future__ import annotations

import time
from typing import Callable

import optuna
from optuna.trial import TrialState

from maac_sb3.scripted.tuning import HEARTBEAT_ATTR, WORKER_ATTR, Worker, create_study, fail_stale_trials, open_storage

ROW = "row"  # the trial's user attribute that names its row (not a parameter: the grid may grow between workers)
STUDY_NAME = "maac_grid"
HOLDING = (TrialState.COMPLETE, TrialState.RUNNING, TrialState.WAITING)


def trial_row(t) -> str | None:
    """The row a trial trains (or, WAITING, was claimed for)."""
    return t.user_attrs.get(ROW)


def held_rows(study: optuna.Study) -> set[str]:
    """Rows some trial holds: finished, being trained, or claimed."""
    return {trial_row(t) for t in study.get_trials(deepcopy=False, states=HOLDING)}


def _fail(study: optuna.Study, trial: optuna.Trial) -> None:
    try:
        study.tell(trial, state=TrialState.FAIL)
    except (RuntimeError, ValueError):  # another worker failed it first (it judged it stale)
        pass


def claim(study: optuna.Study, rows: list[str], worker: Worker, ready: Callable[[str], bool] = lambda row: True
          ) -> tuple[optuna.Trial, str] | None:
    """A trial for the first of ``rows`` that no trial holds and is ``ready`` to train (a row that goes on from
    another waits for it), or for one of ``rows`` claimed and not yet taken (its worker died in between); labelled
    with ``worker``. None when none is left. Two workers that claim the same row at once both get a trial for it:
    the later one fails its own and looks again; a trial that is not one of ``rows``' claims is failed (a claim of
    another worker's rows is put back for it)."""
    while True:
        held = held_rows(study)
        free = [r for r in rows if r not in held and ready(r)]
        waiting = [t for t in study.get_trials(deepcopy=False, states=(TrialState.WAITING,)) if trial_row(t) in rows]
        if not free and not waiting:
            return None
        if free:
            study.enqueue_trial({}, user_attrs={ROW: free[0]})
        trial = study.ask()  # pops the oldest claim: ours, a rival's, or one whose worker died before asking
        row = trial.user_attrs.get(ROW)
        if row is None or row not in rows:  # a rival took our claim (ask made a fresh trial), or it is theirs
            _fail(study, trial)
            if row is not None:
                study.enqueue_trial({}, user_attrs={ROW: row})
            continue
        trial.set_user_attr(WORKER_ATTR, worker.as_attr())
        trial.set_user_attr(HEARTBEAT_ATTR, time.time())
        rivals = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING))
                  if trial_row(t) == row and t.number < trial.number]
        if not rivals:
            return trial, row
        _fail(study, trial)


def work(storage, rows: list[str], train: Callable[[str, Callable[[], None]], float | None],
         study_name: str = STUDY_NAME, stale_after_s: float = 600.0, ready: Callable[[str], bool] = lambda row: True
         ) -> list[str]:
    """Train rows of the study until none is left; returns the rows this worker trained. ``train(row, heartbeat)``
    trains one row (calling ``heartbeat`` now and then) and returns its trial's value (None: no score, the trial
    fails). ``ready(row)``: whether a row can start now."""
    study = create_study(open_storage(storage), study_name, optuna.samplers.RandomSampler())
    worker, trained = Worker(), []
    while True:
        fail_stale_trials(study, worker, stale_after_s)
        got = claim(study, rows, worker, ready)
        if got is None:
            return trained
        trial, row = got
        print(f"grid study {study_name}: trial {trial.number} trains {row}", flush=True)

        def beat(trial=trial) -> None:
            try:
                trial.set_user_attr(HEARTBEAT_ATTR, time.time())
            except optuna.exceptions.UpdateFinishedTrialError:  # judged stale and failed: another worker has it
                raise SystemExit(f"grid study {study_name}: trial {trial.number} ({row}) was failed by another "
                                 "worker; stopping its training") from None

        try:
            value = train(row, beat)
        except BaseException:
            _fail(study, trial)
            raise
        if value is None:
            _fail(study, trial)
            raise SystemExit(f"grid study {study_name}: {row} left no validation score")
        study.tell(trial, value)
        trained.append(row)
