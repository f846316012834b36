# The pipeline with the segment stage on an oriented band (band.py), every pose returned;
# count right and false poses with python docs/experiments/s18/sweep.py F.json:0.497
set -x
mkdir -p "${OUT:-/tmp/lp-s21}"
for f in "$@"; do
PYTHONPATH=docs/experiments/s21 /work/venv/bin/ledgepose bench pipeline --n 300 --negatives ${NEG:-300} --seed ${SEED:-800000} --runtimes onnx --threads 1 --warmup 10 --estimator ${MOD:-band}:$f --cache ${CACHE:-/work/runs/bp_${SEED:-800000}_300_${NEG:-300}.npz} --quiet --out ${OUT:-/tmp/lp-s21}/${MOD:-band}_${SEED:-800000}_$f.json
done
