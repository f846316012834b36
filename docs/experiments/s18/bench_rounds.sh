mkdir -p "${OUT:-/tmp/lp-s18}"
for k in 1 2; do
ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --runtimes onnx --cache ${OUT:-/tmp/lp-s18}/bp_900000_300_100.npz --out ${OUT:-/tmp/lp-s18}/bp_r2_new_$k.json > ${OUT:-/tmp/lp-s18}/bp_r2_new_$k.log 2>&1
PYTHONPATH=docs/experiments/s18 ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --runtimes onnx --estimator pvf:lsd_scale08 --cache ${OUT:-/tmp/lp-s18}/bp_900000_300_100.npz --out ${OUT:-/tmp/lp-s18}/bp_r2_base_$k.json > ${OUT:-/tmp/lp-s18}/bp_r2_base_$k.log 2>&1
done
