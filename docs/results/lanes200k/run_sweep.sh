#!/usr/bin/env bash
# The lane-change sweep of docs/results.md ("The lane-change sweep's rules") under one decided row
# of the factor screen. Run from the checkout root (the synthetic HighD recordings are read from
# runs/synth-highd: `hpamoec highd synth runs/synth-highd --seconds 300 --recordings 2 --seed 100`).
#   run_sweep.sh paper ROW RUNS_DIR       all 9 learning methods + rule + rule-hybrid
#   run_sweep.sh extension ROW RUNS_DIR   hpa-moec + rule + rule-hybrid
# The row's --env-set items apply to every method (they define the MDP), `gamma` to every learning
# method, every other --set item to hpa-moec only (the rules say why). The authors' schedules are
# 40,000 steps long (docs/agent.md): decay_fraction=0.4 of the screen's 100,000 is 0.2 of 200,000;
# a warm-up's learning_starts stays the row's count of transitions. Extra arguments are passed
# on to `hpamoec sweep`; the same command again resumes the sweep folder.
set -euo pipefail
kind=${1:?kind: paper or extension}; row=${2:?ROW}; out=${3:?RUNS_DIR}; shift 3
source "$(dirname "${BASH_SOURCE[0]}")/../screen/rows.sh"
if [ -z "${ROW[$row]+set}" ]; then echo "run_sweep.sh: unknown row '$row' (rows: ${!ROW[*]})" >&2; exit 2; fi
case $kind in
  paper) methods=all ;;
  extension) methods=hpa-moec,rule,rule-hybrid ;;
  *) echo "run_sweep.sh: kind '$kind' must be 'paper' or 'extension'" >&2; exit 2 ;;
esac
items=()
read -ra tok <<< "${ROW[$row]}"
for ((i = 0; i < ${#tok[@]}; i += 2)); do
  flag=${tok[i]}; kv=${tok[i + 1]}
  if [ "$kv" = decay_fraction=0.4 ]; then kv=decay_fraction=0.2; fi
  if [ "$flag" = "--set" ] && [ "${kv%%=*}" != gamma ]; then kv="hpa-moec:$kv"; fi
  items+=("$flag" "$kv")
done
${HPAMOEC:-hpamoec} sweep --methods "$methods" --seeds 0-5 --steps 200000 --preset cpu --recipe authors \
  --num-envs 16 --episodes 200 --scenarios sim,highd --highd-dir runs/synth-highd \
  --eval-at 20000,50000,100000,150000,180000,185000,190000,195000 --eval-at-episodes 100 --workers 2 \
  --out "$out" "${items[@]}" "$@"
