set -x
mkdir -p "${OUT:-/tmp/lp-s18}"
for f in shipped win20 win30 win45 shipped; do
PYTHONPATH=docs/experiments/s18 ledgepose bench pipeline --n 300 --negatives 300 --seed 800000 --runtimes onnx --threads 1 --warmup 10 --estimator pvf:$f --cache ${OUT:-/tmp/lp-s18}/bp_800000_300_300.npz --out ${OUT:-/tmp/lp-s18}/win_800000_$f.json
done
