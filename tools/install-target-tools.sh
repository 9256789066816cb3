#!/usr/bin/env bash
# Installs the compilers and simulators that tools/targets.py uses, from Debian's
# packages. Idempotent: a package that is already installed is left alone, and when
# nothing is missing apt is not called at all (no `apt-get update` either).
#
#   bash tools/install-target-tools.sh          # as root, or with sudo available
#
# Packages: the Arm bare-metal GCC with newlib (nano), QEMU's Arm system emulator
# (for the mps2-an386 board), clang, the AVR GCC with avr-libc and simavr, and CMake.
set -euo pipefail

PACKAGES=(
  gcc-arm-none-eabi
  libnewlib-arm-none-eabi
  binutils-arm-none-eabi
  qemu-system-arm
  clang
  g++
  gcc-avr
  binutils-avr
  avr-libc
  simavr
  cmake
  make
)

missing=()
for pkg in "${PACKAGES[@]}"; do
  # dpkg-query prints "install ok installed" only for a package that is fully installed.
  status="$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)"
  if [[ "$status" != "install ok installed" ]]; then
    missing+=("$pkg")
  fi
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-target-tools: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

SUDO=()
if [[ "$(id -u)" -ne 0 ]]; then
  SUDO=(sudo)
fi

echo "install-target-tools: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get update -qq
"${SUDO[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "install-target-tools: done"
