#!/usr/bin/env bash
# Launch, or resume, the shipped RL baseline runs in the background, one after another.
# Afterwards `python -m baselines.rl.ship RUN...` copies a method's runs into
# baselines/rl/checkpoints/ and prints the leaderboard command for its entry.
#
#   bash baselines/rl/train_all.sh                      # every run of RUNS, under nohup
#   RUNS="MCAWaypoint-v0:ppo:1" EXTRA="--n-envs 4" bash baselines/rl/train_all.sh
#   bash baselines/rl/train_all.sh --foreground         # same, in this shell
#
# Every run is `python -m baselines.rl.train --resume ...`: it continues from the run's last
# checkpoint when there is one and starts it otherwise, so the script can be started again in
# a later session and goes on where it stopped. Runs go one at a time (the machines have few
# cores; PPO and SAC here use one torch thread). Logs: $OUT/logs/; the loop's pid is in
# $OUT/logs/train_all.pid. To stop cleanly, send SIGTERM to a run's python process (its pid is
# in RUN/training.json): it saves a checkpoint first.
#
# Environment: PYTHON (default .venv/bin/python if present, else python), OUT (default runs),
# RUNS (ENV:ALGO:SEED items), EXTRA (more flags for every run).
set -euo pipefail
cd "$(dirname "$0")/../.."

if [[ -z "${PYTHON:-}" ]]; then
  if [[ -x .venv/bin/python ]]; then PYTHON=.venv/bin/python; else PYTHON=python; fi
fi
OUT=${OUT:-runs}
RUNS=${RUNS:-"MCAWaypoint-v0:ppo:1 MCAWaypoint-v0:ppo:2 MCAWaypoint-v0:ppo:3 MCAWaypoint-v0:sac:1 MCAWaypoint-v0:sac:2 MCAWaypoint-v0:sac:3 formation_v0:ppo:1 formation_v0:ppo:2 formation_v0:ppo:3"}
EXTRA=${EXTRA:-}
mkdir -p "$OUT/logs"

if [[ "${1:-}" != "--foreground" ]]; then
  PYTHON="$PYTHON" OUT="$OUT" RUNS="$RUNS" EXTRA="$EXTRA" nohup bash "$0" --foreground >> "$OUT/logs/train_all.log" 2>&1 < /dev/null &
  echo $! > "$OUT/logs/train_all.pid"
  echo "train_all started (pid $!); log: $OUT/logs/train_all.log"
  exit 0
fi

status=0
for spec in $RUNS; do
  IFS=: read -r env algo seed <<< "$spec"
  log="$OUT/logs/${env}__${algo}__s${seed}.log"
  echo "$(date '+%F %T') start  $env $algo seed $seed (log $log)"
  # shellcheck disable=SC2086  # EXTRA holds several flags
  if "$PYTHON" -m baselines.rl.train --env "$env" --algo "$algo" --seed "$seed" --out "$OUT" \
      --resume --no-progress-bar $EXTRA >> "$log" 2>&1; then
    echo "$(date '+%F %T') done   $env $algo seed $seed"
  else
    echo "$(date '+%F %T') FAILED $env $algo seed $seed (exit $?; see $log)"
    status=1
  fi
done
exit $status
