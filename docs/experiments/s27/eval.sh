# The pipeline with every pose returned for each factory of alt.py named, on N + NEG frames
# of SEED (`N`, `NEG`, `SEED`, `OUT`, `TAG`, `CACHE` as in docs/experiments/s23/eval.sh;
# `ALT_K`, `ALT_GAP` as in alt.py); count with python docs/experiments/s22/combine.py
# NAME=THR:F.json
MOD=${MOD:-alt} DIR=docs/experiments/s27 PREFIX=${PREFIX:-alt} OUT=${OUT:-/tmp/lp-s27} \
    exec bash docs/experiments/s23/eval.sh "$@"
