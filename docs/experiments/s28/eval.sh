# The pipeline with every pose returned for each factory of det.py named, on N + NEG frames
# of SEED (`N`, `NEG`, `SEED`, `OUT`, `TAG`, `CACHE` as in docs/experiments/s23/eval.sh);
# count with python docs/experiments/s22/combine.py NAME=THR:F.json
MOD=${MOD:-det} DIR=docs/experiments/s28 PREFIX=${PREFIX:-det} OUT=${OUT:-/tmp/lp-s28} \
    exec bash docs/experiments/s23/eval.sh "$@"
