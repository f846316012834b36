# The pipeline with every pose returned for each factory of pv.py named, on N + NEG frames of
# SEED ($PVW: the verifier file of `new`; `N`, `NEG`, `SEED`, `OUT`, `TAG`, `CACHE` as in
# docs/experiments/s23/eval.sh); count with python docs/experiments/s22/combine.py NAME=THR:F.json
MOD=pv DIR=docs/experiments/s26 PREFIX=pv OUT=${OUT:-/tmp/lp-s26} exec bash docs/experiments/s23/eval.sh "$@"
