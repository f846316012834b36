# Interleaved rounds of the pipeline bench's frames (300 + 100, seed 900000, one process and
# two, onnxruntime): the shipped estimator (`nr:current`) and the one shipped before this
# session (`nr:previous`, $DETPREV and $PVPREV, see nr.py), each at its own threshold; from
# the repository root (`ROUNDS`, `OUT` as in docs/experiments/s22/bench_rounds.sh).
MOD=nr DIR=docs/experiments/s24 OUT=${OUT:-/tmp/lp-s24} exec bash docs/experiments/s22/bench_rounds.sh
