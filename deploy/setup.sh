#!/usr/bin/env bash
# Installs every build, test and run dependency of demd from Debian's packages. Idempotent:
# runs apt-get only when a package is missing.
set -euo pipefail

packages=(
  build-essential cmake pkg-config git clang-tidy
  clang-16 libfuzzer-16-dev libclang-rt-16-dev
  nlohmann-json3-dev libhdf5-dev hdf5-tools
  libgtest-dev libgmock-dev googletest libbenchmark-dev
  libboost-dev libsqlite3-dev sqlite3 libssl-dev
  python3 python3-numpy python3-h5py python3-matplotlib python3-venv python3-jsonschema
  python3-nbclient python3-nbformat python3-ipykernel chromium fonts-dejavu-core
  qemu-user
  curl procps
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
