#!/usr/bin/env bash
# The check of a refactor that changes no number (docs/notes, the house clean-up): the
# demo's run file, a free beat and a clamped beat, made by the source tree SRC into OUT.
# Run it for two trees, then compare:
#
#   bash benchmarks/bit_identical.sh /path/to/old-checkout old/
#   bash benchmarks/bit_identical.sh .                    new/
#   python benchmarks/bit_identical.py old/ new/          # BIT-IDENTICAL, or the variables that differ
set -euo pipefail
src=$(cd "$1" && pwd); mkdir -p "$2"; cd "$2"
run() { PYTHONPATH="$src" python -c "import sys; from sperm.cli import main; sys.exit(main())" "$@"; }
run demo --out demo --movie-beats 0 --no-progress --overwrite > demo.log 2>&1
run run --Sp 4 --mu-a 5820 --t-end 6 --nf 61 --nh 80 --no-progress -o free.nc --overwrite > free.log 2>&1
run run --Sp 5.9049 --mu-a 8000 --base clamped --zeta 0.3 --D 0 --epsilon 0.004 --nf 61 \
    --t-end 10 --no-progress -o clamped.nc --overwrite > clamped.log 2>&1
echo "wrote demo/run.nc, free.nc, clamped.nc in $PWD"
