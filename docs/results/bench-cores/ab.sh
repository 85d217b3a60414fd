#!/bin/bash
# A/B on a quiet machine: run.cores shared vs learner_apart, alternated twice, tree at $1
t=$1; out=/work/runs/ab-cores; mkdir -p $out
for round in 1 2; do
  for arm in shared learner_apart; do
    cd /tmp/tree-$t && PYTHONPATH=/tmp/tree-$t /work/main/.venv/bin/python -c "import sys; from optima.cli import main; sys.exit(main())" bench pipeline --json --seconds 45 --no-split --set run.cores=$arm > $out/$arm-$round.json 2> $out/$arm-$round.log
  done
done
echo done > $out/DONE
