set -x
mkdir -p "${OUT:-/tmp/lp-s18}"
for f in "$@"; do
PYTHONPATH=docs/experiments/s18 ledgepose bench pipeline --n 300 --negatives 300 --seed ${SEED:-800000} --runtimes onnx --threads 1 --warmup 10 --estimator pvf:$f --cache ${OUT:-/tmp/lp-s18}/bp_${SEED:-800000}_300_300.npz --out ${OUT:-/tmp/lp-s18}/seg_${SEED:-800000}_$f.json
done
