# The pipeline bench's extra rounds, interleaved: the shipped estimator (the verifier, in
# onnxruntime, choosing among two pairs), k1 (the search's best pair), k1_torch (the
# estimator as shipped before: best pair, verifier in torch eager); from the repository root.
mkdir -p "${OUT:-/tmp/lp-s19}"
for k in ${ROUNDS:-1 2}; do
/work/venv/bin/ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --runtimes onnx --cache /work/runs/bp_900000_300_100.npz --out ${OUT:-/tmp/lp-s19}/bp_new_$k.json > ${OUT:-/tmp/lp-s19}/bp_new_$k.log 2>&1
for f in ${BASELINES:-k1 k1_torch}; do
PYTHONPATH=docs/experiments/s19 /work/venv/bin/ledgepose bench pipeline --n 300 --negatives 100 --threads 1 --processes 2 --runtimes onnx --estimator pvf19:$f --cache /work/runs/bp_900000_300_100.npz --out ${OUT:-/tmp/lp-s19}/bp_${f}_$k.json > ${OUT:-/tmp/lp-s19}/bp_${f}_$k.log 2>&1
done
done
