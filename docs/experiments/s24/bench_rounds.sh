# Interleaved rounds of the pipeline bench's frames (300 + 100, seed 900000, two processes,
# onnxruntime): the shipped estimator (`current`) and the one shipped before this session
# (`previous`, $DETPREV and $PVPREV, see nr.py), each at its own threshold; from the
# repository root.
mkdir -p "${OUT:-/tmp/lp-s24}"
for k in ${ROUNDS:-1 2}; do
for f in current previous; do
PYTHONPATH=docs/experiments/s24 /work/venv/bin/ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --runtimes onnx --estimator nr:$f --cache /work/runs/bp_900000_300_100.npz --quiet --out ${OUT:-/tmp/lp-s24}/bp_${f}_$k.json > ${OUT:-/tmp/lp-s24}/bp_${f}_$k.log 2>&1
done
done
