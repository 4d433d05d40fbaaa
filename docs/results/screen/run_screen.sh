#!/usr/bin/env bash
# The factor screen of docs/results.md ("The factor screen"): `hpamoec train` runs with validation
# only (no test episode is run). Usage: run_screen.sh RUNS_DIR METHOD SEED ROW [ROW ...]
# Each run resumes where it stopped (--resume); a finished run (RUN/trained) is skipped.
set -euo pipefail
runs=$1; method=$2; seed=$3; shift 3
declare -A ROW=(
  [F0]=""
  [F1]="--env-set action.target_lane=persistent"
  [F2]="--env-set action.path_length_offset=remaining"
  [F3]="--env-set action.brake_max=3.7 --env-set action.stanley_gain=0.5"
  [F4]="--env-set action.target_lane=persistent --env-set action.path_length_offset=remaining --env-set action.brake_max=3.7 --env-set action.stanley_gain=0.5"
)
ROW[F5]="${ROW[F4]} --env-set simulation_frequency=5 --env-set policy_frequency=0.5"
ROW[F6]="${ROW[F4]} --set gamma=0.95"
ROW[F7]="${ROW[F4]} --env-set reward.normalize=false"
ROW[F8]="${ROW[F5]} --set gamma=0.95"
ROW[F9]="${ROW[F4]} --set exploration=authors-gate --set schedule=linear --set epsilon_start=0.5 --set epsilon_end=0.01 --set noise_std_start=0.2 --set noise_std_end=0.001 --set decay_fraction=0.4"
ROW[F10]="${ROW[F9]} --set test_option=least-uncertain"
# extension rows beyond the paper (HPA-MoEC only; docs/agent.md, "Extensions beyond the paper")
ROW[E1]="${ROW[F4]} --set exploration_guard=mobil"
ROW[E2]="${ROW[F4]} --set warmup=rule-hybrid --set learning_starts=10000"
ROW[E3]="${ROW[E1]} --set warmup=rule-hybrid --set learning_starts=10000"
for row in "$@"; do
  out="$runs/$row/$method/seed$seed"
  if [ -f "$out/trained" ]; then echo "$row $method seed$seed: done"; continue; fi
  common=(--algo "$method" --preset cpu --recipe authors --steps 100000 --seed "$seed"
          --eval-every 10000 --val-episodes 20 --out "$out" --no-progress)
  if [ -f "$out/checkpoints/latest.pt" ]; then
    hpamoec train --resume --out "$out" --no-progress
  else
    # shellcheck disable=SC2086
    hpamoec train "${common[@]}" ${ROW[$row]}
  fi
  date -u +%FT%TZ > "$out/trained"  # train returned 0: the run reached --steps
done
