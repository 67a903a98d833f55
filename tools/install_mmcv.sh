#!/usr/bin/env bash
# Install mmcv 2.1.0 with its compiled ops (mmdet3d 1.4.0 needs mmcv < 2.2; 2.1.0 ships no wheels
# for recent torch). With a folder of prebuilt wheels as $1, take the wheel from there; otherwise
# build from source with CPU ops (15 to 35 minutes on 2 cores; with CUDA available it builds the
# CUDA ops too). The build needs setuptools < 70 and no build isolation (it compiles against the
# installed torch); setuptools is restored afterwards, since torch 2.13 declares setuptools >= 77.
# MMCV_NO_DEPS=1 installs mmcv without its dependencies (make setup-full has installed them, and
# resolving them again would pull mmengine's opencv-python).
set -euo pipefail
PY=${PYTHON:-python3}
WHEELS=${1:-}
NODEPS=${MMCV_NO_DEPS:+--no-deps}
if [ -n "$WHEELS" ] && ls "$WHEELS"/mmcv-2.1.0-*.whl >/dev/null 2>&1; then
  $PY -m pip install -q $NODEPS --find-links "$WHEELS" mmcv==2.1.0
else
  echo "Building mmcv 2.1.0 from source with ops (15-35 minutes on 2 cores)..."
  $PY -m pip install -q "setuptools<70" ninja psutil
  MMCV_WITH_OPS=1 $PY -m pip install $NODEPS --no-build-isolation mmcv==2.1.0
  $PY -m pip install -q "setuptools>=77"
fi
$PY -c "import mmcv, mmcv.ops; print('mmcv', mmcv.__version__, 'with ops')"
