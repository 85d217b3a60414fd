#!/usr/bin/env bash
# A digest of what the image's package step is built from (the Dockerfile's SOURCES): `make image` and the
# compose test pass it, so changed sources rebuild that step and unchanged ones reuse it.
set -euo pipefail
cd "$(dirname "$0")/.."
find optima services pyproject.toml README.md -type f ! -name '*.pyc' ! -path '*/__pycache__/*' | LC_ALL=C sort \
  | xargs sha256sum | sha256sum | cut -c1-16
