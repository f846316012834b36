# The pipeline bench, then extra rounds interleaved: the shipped estimator (the wide-patch
# verifier) and `previous` (the verifier shipped before, $PVPREV), each at its own
# threshold, one process and two; from the repository root.
mkdir -p "${OUT:-/tmp/lp-s21}"
/work/venv/bin/ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --cache /work/runs/bp_900000_300_100.npz --out ${OUT:-/tmp/lp-s21}/bench_pipeline.json > ${OUT:-/tmp/lp-s21}/bench_pipeline.log 2>&1
for k in ${ROUNDS:-1 2}; do
for f in current previous; do
PYTHONPATH=docs/experiments/s21 /work/venv/bin/ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --runtimes onnx --estimator pvw:$f --cache /work/runs/bp_900000_300_100.npz --quiet --out ${OUT:-/tmp/lp-s21}/bp_${f}_$k.json > ${OUT:-/tmp/lp-s21}/bp_${f}_$k.log 2>&1
done
done
