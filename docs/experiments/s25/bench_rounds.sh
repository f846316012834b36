# Interleaved rounds of the pipeline bench's frames (300 + 100, seed 900000, one process and
# two, onnxruntime): the shipped estimator (`xs:current`) and the same without the
# cross-section re-ranking (`xs:previous`), each at the verifier's threshold; from the
# repository root (`ROUNDS`, `OUT` as in docs/experiments/s22/bench_rounds.sh).
MOD=xs DIR=docs/experiments/s25 OUT=${OUT:-/tmp/lp-s25} exec bash docs/experiments/s22/bench_rounds.sh
