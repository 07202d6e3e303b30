#!/usr/bin/env bash
# Wheels bench_gpu.py needs beside a GPU machine's own JAX, NumPy and optax (Python 3.12,
# x86-64): quadjax's pydantic and ruamel.yaml, at the versions of requirements/lock.txt.
# Run here, in the repository root; the wheels land in .whl/ (ignored by git).
#
#   bash benchmarks/gpu_wheels.sh
#   # then, on the GPU machine, from the repository root with .whl carried along:
#   python3 -m pip install -q --no-index --no-deps --target /tmp/site .whl/*.whl \
#     && PYTHONPATH=/tmp/site python3 benchmarks/bench_gpu.py --out gpu.json
set -euo pipefail
names=(pydantic pydantic_core annotated-types typing-inspection ruamel.yaml)
pins=()
for name in "${names[@]}"; do
  pin=$(grep -i -E "^${name//[-_]/[-_]}==" requirements/lock.txt || true)
  [ -n "$pin" ] || { echo "gpu_wheels.sh: $name is not in requirements/lock.txt" >&2; exit 1; }
  pins+=("$pin")
done
grep -qx '/.whl/' .git/info/exclude 2>/dev/null || echo '/.whl/' >> .git/info/exclude
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
  --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 \
  --platform manylinux2014_x86_64 -d .whl "${pins[@]}"
ls .whl
