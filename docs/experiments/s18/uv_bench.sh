set -x
mkdir -p "${OUT:-/tmp/lp-s18}"
for seed in 800000 950000; do for w in camera altitude; do
ledgepose bench pipeline --n 300 --negatives 300 --seed $seed --runtimes onnx --threads 1 --warmup 0 --without $w --min-score 0 --sweep 0.05,0.2,0.3,0.31,0.32,0.33,0.4 --cache ${OUT:-/tmp/lp-s18}/bp_${seed}_300_300.npz --out ${OUT:-/tmp/lp-s18}/uvb_${seed}_$w.json
done; done
