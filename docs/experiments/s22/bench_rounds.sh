# Interleaved rounds of the pipeline bench's frames (300 + 100, seed 900000, one process and
# two, onnxruntime): the shipped estimator (`current`) and the one shipped before this
# session (`previous`, $PVPREV), each at its own threshold; from the repository root.
# MOD / DIR: the factories' module and its folder (default pv22 here; the twenty-fourth
# session's `docs/experiments/s24/bench_rounds.sh` runs this with its own).
MOD=${MOD:-pv22}; DIR=${DIR:-docs/experiments/s22}; OUT=${OUT:-/tmp/lp-s22}
mkdir -p "$OUT"
for k in ${ROUNDS:-1 2}; do
for f in current previous; do
PYTHONPATH=$DIR /work/venv/bin/ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --runtimes onnx --estimator $MOD:$f --cache /work/runs/bp_900000_300_100.npz --quiet --out $OUT/bp_${f}_$k.json > $OUT/bp_${f}_$k.log 2>&1
done
done
