# The pipeline with every pose returned for each factory of nr.py named, on N + NEG frames
# of SEED ($DETW: detector weights, $PVW: verifier file); count with
# python docs/experiments/s22/combine.py NAME=THR:F.json
set -x
N=${N:-300}; NEG=${NEG:-300}; SEED=${SEED:-800000}; OUT=${OUT:-/tmp/lp-s24}
mkdir -p "$OUT"
for f in "$@"; do
PYTHONPATH=docs/experiments/s24 /work/venv/bin/ledgepose bench pipeline --n $N --negatives $NEG --seed $SEED --runtimes onnx --threads 1 --warmup 10 --estimator nr:$f --cache ${CACHE:-/work/runs/bp_${SEED}_${N}_${NEG}.npz} --quiet --out $OUT/nr_${SEED}_${f}${TAG:-}.json
done
