#!/usr/bin/env bash
# The factor screen of docs/results.md ("The factor screen"): `hpamoec train` runs with validation
# only (no test episode is run). Usage: run_screen.sh RUNS_DIR METHOD SEED ROW [ROW ...]
# Each run resumes where it stopped (--resume); a finished run (RUN/trained) is skipped.
set -euo pipefail
runs=$1; method=$2; seed=$3; shift 3
source "$(dirname "${BASH_SOURCE[0]}")/rows.sh"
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
