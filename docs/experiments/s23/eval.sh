# The pipeline with every pose returned for each factory of axis_thr.py named, on N + NEG
# frames of SEED ($PVW: a verifier file in place of the shipped one); count with
# python docs/experiments/s22/combine.py NAME=THR:F.json
# MOD / DIR / PREFIX: the factories' module, its folder and the output files' prefix
# (default axis_thr here; the twenty-fourth session's `docs/experiments/s24/eval.sh` runs
# this with its own).
set -x
N=${N:-300}; NEG=${NEG:-300}; SEED=${SEED:-800000}; OUT=${OUT:-/tmp/lp-s23}
MOD=${MOD:-axis_thr}; DIR=${DIR:-docs/experiments/s23}; PREFIX=${PREFIX:-axis}
mkdir -p "$OUT"
for f in "$@"; do
PYTHONPATH=$DIR /work/venv/bin/ledgepose bench pipeline --n $N --negatives $NEG --seed $SEED --runtimes onnx --threads 1 --warmup 10 --estimator $MOD:$f --cache ${CACHE:-/work/runs/bp_${SEED}_${N}_${NEG}.npz} --quiet --out $OUT/${PREFIX}_${SEED}_${f}${TAG:-}.json
done
