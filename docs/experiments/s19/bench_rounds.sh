# The pipeline bench's extra rounds: the shipped estimator (the verifier choosing among two
# pairs) and the baseline k1 (the search's best pair) interleaved; from the repository root.
mkdir -p "${OUT:-/tmp/lp-s19}"
for k in ${ROUNDS:-1 2}; do
/work/venv/bin/ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --runtimes onnx --cache /work/runs/bp_900000_300_100.npz --out ${OUT:-/tmp/lp-s19}/bp_new_$k.json > ${OUT:-/tmp/lp-s19}/bp_new_$k.log 2>&1
PYTHONPATH=docs/experiments/s19 /work/venv/bin/ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --runtimes onnx --estimator pvf19:k1 --cache /work/runs/bp_900000_300_100.npz --out ${OUT:-/tmp/lp-s19}/bp_base_$k.json > ${OUT:-/tmp/lp-s19}/bp_base_$k.log 2>&1
done
