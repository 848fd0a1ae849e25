#!/usr/bin/env bash
# Pack every wheel the GPU machine needs into 3 carried parts instead of 4 (see
# ../shared/gpu/README.md for the machine and its limits). Run here after `../shared/gpu/stage`
# has written .gpu/part.* and the extra wheels are in .whl/ (ConfigSpace, more_itertools, scipy,
# mujoco-core for Python 3.12; BENCHMARKS.md says why). Writes .gpu2/part.NN and
# .gpu2/install (both ignored through .git/info/exclude). On the machine: one call per part,
# `.gpu2/install stash` with the part and .gpu2/install carried; the last call goes on with
# `.gpu2/install setup N && . /tmp/gpuenv && PART=... bash benchmarks/gpu_run.sh`.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/site" .gpu2
cat .gpu/part.* | tar -C "$tmp" -xf -
for w in "$tmp"/wheels/*.whl .whl/*.whl; do unzip -q -o "$w" -d "$tmp/site"; done
tar -C "$tmp" -cf - site | xz -T0 -6 > "$tmp/site.tar.xz"
rm -f .gpu2/part.*
split -b 48800000 -d -a 2 "$tmp/site.tar.xz" .gpu2/part.
cp scripts/gpu_install.sh .gpu2/install
grep -qx "/.gpu2/" .git/info/exclude || echo "/.gpu2/" >> .git/info/exclude
ls -l .gpu2
