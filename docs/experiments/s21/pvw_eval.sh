# The pipeline with the shipped verifier and with the wide-patch verifier ($PVW), every
# pose returned; count with python docs/experiments/s18/sweep.py F.json:THRESHOLD
set -x
mkdir -p "${OUT:-/tmp/lp-s21}"
for f in "$@"; do
PVW=${PVW:-/work/runs/choice/pv_wide.pt} PYTHONPATH=docs/experiments/s21 /work/venv/bin/ledgepose bench pipeline --n 300 --negatives 300 --seed ${SEED:-800000} --runtimes onnx --threads 1 --warmup 10 --estimator pvw:$f --cache ${CACHE:-/work/runs/bp_${SEED:-800000}_300_300.npz} --quiet --out ${OUT:-/tmp/lp-s21}/pvw_${SEED:-800000}_$f.json
done
