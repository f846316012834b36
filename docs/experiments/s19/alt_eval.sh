# The pipeline with the verifier choosing among K pairs (pvf19.py), every pose returned.
set -x
mkdir -p "${OUT:-/tmp/lp-s19}"
for f in "$@"; do
PYTHONPATH=docs/experiments/s19 /work/venv/bin/ledgepose bench pipeline --n 300 --negatives 300 --seed ${SEED:-800000} --runtimes onnx --threads 1 --warmup 10 --estimator pvf19:$f --cache ${CACHE:-/work/runs/bp_${SEED:-800000}_300_300.npz} --out ${OUT:-/tmp/lp-s19}/alt_${SEED:-800000}_$f.json
done
