# The pipeline with every pose returned for each factory of nr.py named, on N + NEG frames
# of SEED ($DETW: detector weights, $PVW: verifier file; `N`, `NEG`, `SEED`, `OUT`, `TAG`,
# `CACHE` as in docs/experiments/s23/eval.sh); count with
# python docs/experiments/s22/combine.py NAME=THR:F.json
MOD=nr DIR=docs/experiments/s24 PREFIX=nr OUT=${OUT:-/tmp/lp-s24} exec bash docs/experiments/s23/eval.sh "$@"
