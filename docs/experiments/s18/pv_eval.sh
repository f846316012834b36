set -x
mkdir -p "${OUT:-/tmp/lp-s18}"
for seed in 800000 950000; do for f in shipped pv18; do
PYTHONPATH=docs/experiments/s18 ledgepose bench pipeline --n 300 --negatives 300 --seed $seed --runtimes onnx --threads 1 --warmup 0 --estimator pvf:$f --cache ${OUT:-/tmp/lp-s18}/bp_${seed}_300_300.npz --out ${OUT:-/tmp/lp-s18}/pve_${seed}_$f.json
done; done
