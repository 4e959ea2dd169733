#!/usr/bin/env bash
# Commit a MAAC paper run's trace as it trains, so a lost machine leaves it: at each new 100k checkpoint,
# `reproduce.py --progress RUN` (a policy snapshot per checkpoint and the validation scores, into
# benchmarks/paper/models/RUN/), then a commit of that folder alone (other staged work is left as it is).
#
#   nohup benchmarks/paper/watch_progress.sh maac_semi_s5 > runs/watch_maac_semi_s5.log 2>&1 &
#
# Run it from the repository root beside the training (it is light: one thread, niced, once per checkpoint);
# PYTHON names the interpreter (default .venv/bin/python). Kill it before the session ends.
set -u
RUN=${1:?usage: watch_progress.sh RUN}
PYTHON=${PYTHON:-.venv/bin/python}
export PYTHONPATH="$PWD:$PWD/envs${PYTHONPATH:+:$PYTHONPATH}" OMP_NUM_THREADS=1
folder=$("$PYTHON" -c "from benchmarks.paper import common as C; print(C.run_dir(C.RUNS['$RUN']))") || exit 2
seen=""
while true; do
  sleep "${WATCH_INTERVAL:-240}"
  first=$(ls "$folder"/rl_model_*_steps.zip 2>/dev/null | sort -V | head -n 1)
  # published: its record replaces the trace (a record older than this training, e.g. a run trained again, is not)
  if [ -n "$first" ] && [ "benchmarks/paper/models/$RUN.json" -nt "$first" ]; then
    echo "$RUN is published; stopping"; exit 0
  fi
  latest=$(ls "$folder"/rl_model_*_steps.zip 2>/dev/null | sort -V | tail -n 1)
  [ -n "$latest" ] && [ "$latest" != "$seen" ] || continue
  age=$(( $(date +%s) - $(stat -c %Y "$latest") ))
  # written whole: wait out its first minute here (skipping to the next wake-up can lock onto the checkpoints' period)
  [ "$age" -gt 60 ] || sleep $(( 61 - age ))
  steps=${latest##*rl_model_}; steps=${steps%_steps.zip}
  validated=$(tail -n 1 "$folder/validation.csv" 2>/dev/null | cut -d, -f1)
  # the checkpoint is saved before its validation runs: wait for its row (paper runs validate at every checkpoint)
  [[ "$validated" =~ ^[0-9]+$ ]] && [ "$validated" -ge "$steps" ] || continue
  nice -n 10 "$PYTHON" benchmarks/paper/reproduce.py --progress "$RUN" || continue
  msg=$("$PYTHON" -c "
import json
v = json.load(open('benchmarks/paper/models/$RUN/progress.json'))['validation'][-1]
t = v['transitions']
print(f\"$RUN at {t / 1e6:g}M\" if t >= 1e6 else f\"$RUN at {t // 1000}k\", end='')
print(f\": its policy snapshots and validation {v['collected']:.1f} ± {v['collected_ci95']:.1f}\")") \
    || msg="$RUN: its policy snapshots so far"
  git add "benchmarks/paper/models/$RUN" || continue
  if git diff --cached --quiet -- "benchmarks/paper/models/$RUN"; then
    seen=$latest  # committed already (a watcher started again after its run's last checkpoint)
  elif git commit -q -m "$msg" -- "benchmarks/paper/models/$RUN"; then
    seen=$latest && echo "$(date -u +%H:%M) $msg"
  fi
done
