#!/bin/bash
# A/B: before (0165cd4) vs after (values in the buffer), alternated, quiet machine
out=/work/runs/ab-values; mkdir -p $out
for round in 1 2; do
  for t in before after; do
    cd /tmp/tree-$t && PYTHONPATH=/tmp/tree-$t /work/main/.venv/bin/python -c "import sys; from optima.cli import main; sys.exit(main())" bench pipeline --json --seconds 45 --no-split > $out/$t-$round.json 2> $out/$t-$round.log
  done
done
echo done > $out/DONE
