#!/bin/sh
# Installs the Debian packages shellmesh needs, only those that are missing.
# Used by the Makefile (make, make run, make test), .ci/run and docker/Dockerfile.
#   scripts/install-deps.sh          what building and testing need
#   scripts/install-deps.sh --bench  that, plus the benchmark peers' libraries (bench/run.sh)
set -eu

PKGS="build-essential pkg-config libembree-dev libdraco-dev draco libmicrohttpd-dev \
libcjson-dev libgmp-dev libpng-dev libomp-dev curl jq python3 python3-meshio python3-yaml gmsh \
tetgen time redis-server redis-tools libhiredis-dev openssl clang libclang-rt-14-dev \
libcurl4-openssl-dev"
# Only for make bench: OpenVDB for the distance-field peer (bench/vdb_sdf.cpp); its headers
# include Boost's, which libopenvdb-dev does not pull in.
BENCH_PKGS="libopenvdb-dev libtbb-dev libboost-dev python3-numpy"

case "${1:-}" in
"") ;;
--bench) PKGS="$PKGS $BENCH_PKGS" ;;
*) echo "usage: $0 [--bench]" >&2; exit 2 ;;
esac

missing=""
for p in $PKGS; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing="$missing $p"
    fi
done

if [ -z "$missing" ]; then
    exit 0
fi

echo "install-deps: installing:$missing" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq >&2
# shellcheck disable=SC2086
$SUDO apt-get install -y -qq --no-install-recommends $missing >&2
