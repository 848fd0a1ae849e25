#!/usr/bin/env bash
# On the GPU machine: 'stash' keeps the carried parts under /root/stage2; 'setup N' joins the
# N parts (an xz tar of site-packages: every wheel unpacked) into /tmp/site, writes /tmp/gpuenv.
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
  stash)
    mkdir -p /root/stage2
    for f in .gpu2/part.*; do [ -f "$f" ] && cp "$f" /root/stage2/; done
    ls /root/stage2 ;;
  setup)
    n=${2:?number of parts}
    have=$(ls /root/stage2/part.* 2>/dev/null | wc -l)
    [ "$have" -eq "$n" ] || { echo "install: $have of $n parts here" >&2; exit 3; }
    if [ ! -f /tmp/site/.done ]; then
      cat /root/stage2/part.* > /tmp/site.tar.xz
      python3 -c "import tarfile; tarfile.open('/tmp/site.tar.xz', 'r:xz').extractall('/tmp')"
      touch /tmp/site/.done
    fi
    echo "export PYTHONPATH=/tmp/site:$PWD\${PYTHONPATH:+:\$PYTHONPATH}; export PYTHONUNBUFFERED=1" > /tmp/gpuenv
    PYTHONPATH=/tmp/site python3 -c "import warp as wp; wp.init()" ;;
  *) echo "usage: install stash | setup N" >&2; exit 2 ;;
esac
