# The pipeline with every pose returned for each factory of xs.py named, on N + NEG frames
# of SEED ($XSW: a cross-section model file in place of the shipped one, $XSRW: its rank
# weight; `N`, `NEG`, `SEED`, `OUT`, `TAG`, `CACHE` as in docs/experiments/s23/eval.sh);
# count with python docs/experiments/s22/combine.py NAME=THR:F.json
MOD=xs DIR=docs/experiments/s25 PREFIX=xs OUT=${OUT:-/tmp/lp-s25} exec bash docs/experiments/s23/eval.sh "$@"
