#!/usr/bin/env bash
# Regenerates every committed report from its committed runs into a scratch folder and compares
# them byte for byte (issue 39: a refactor changes no report). Usage: scripts/check_reports.sh [OUT]
# Exit status 0 when every file is identical; the differing files are listed otherwise.
set -uo pipefail
out=${1:-$(mktemp -d)}
mkdir -p "$out"
status=0
check() {  # check NAME COMMITTED_DIR -- COMMAND...
  local name=$1 ref=$2; shift 3
  if ! "$@" > "$out/$name.log" 2>&1; then echo "FAIL $name: $* (see $out/$name.log)"; status=1; return; fi
  if diff -rq "$ref" "$out/$name" > "$out/$name.diff"; then echo "same $name"
  else echo "DIFF $name:"; sed 's/^/  /' "$out/$name.diff"; status=1; fi
}
check authors200k docs/results/authors200k -- hpamoec report results/authors200k results/authors200k-rule-hybrid --out "$out/authors200k"
check full200k docs/results/full200k -- hpamoec report results/full200k --out "$out/full200k"
check full200k-6seeds docs/results/full200k-6seeds -- hpamoec report results/full200k results/full200k-seeds3-5 --out "$out/full200k-6seeds"
check cpu20k docs/results/cpu20k -- hpamoec report results/cpu20k --out "$out/cpu20k"
check op20k docs/results/op20k -- hpamoec report results/op20k --out "$out/op20k"
check size50k-cpu docs/results/size50k-cpu -- hpamoec report results/size50k-cpu --out "$out/size50k-cpu"
check size50k-paper docs/results/size50k-paper -- hpamoec report results/size50k-paper --out "$out/size50k-paper"
check recipes docs/results/recipes -- hpamoec compare paper=docs/results/full200k-6seeds authors=docs/results/authors200k --out "$out/recipes"
check size50k docs/results/size50k -- hpamoec compare cpu=docs/results/size50k-cpu paper=docs/results/size50k-paper --out "$out/size50k"
check front50k results/front50k/report -- hpamoec front --report --out results/front50k --report-out "$out/front50k"
exit $status
