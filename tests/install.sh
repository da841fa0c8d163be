#!/usr/bin/env bash
# Installs what the tests need beyond the Rust toolchain: Mesa's software Vulkan for the pictures
# (tests/render.rs: wgpu finds the llvmpipe adapter on a machine without a GPU), Slurm and munge for the cluster
# test (tests/slurm.rs starts a one-node Slurm itself), then the browser test's Chromium and playwright-core
# (tests/browser/install.sh). Idempotent; apt needs root, and without it this says what to run.
set -euo pipefail
cd "$(dirname "$0")"

if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || ! ldconfig -p | grep -c libvulkan.so.1 >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "install.sh: installing Mesa's software Vulkan (mesa-vulkan-drivers, libvulkan1)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends mesa-vulkan-drivers libvulkan1
  else
    echo "install.sh: Mesa's software Vulkan is missing; as root: apt-get install mesa-vulkan-drivers libvulkan1" >&2
    exit 1
  fi
else
  echo "install.sh: Mesa's software Vulkan is installed"
fi

if [ ! -x /usr/sbin/slurmctld ] || [ ! -x /usr/sbin/slurmd ] || [ ! -x /usr/sbin/munged ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "install.sh: installing Slurm and munge (slurm-wlm, munge)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge
  else
    echo "install.sh: Slurm is missing; as root: apt-get install slurm-wlm munge" >&2
    exit 1
  fi
else
  echo "install.sh: Slurm and munge are installed"
fi

# ffmpeg makes capflow render's MP4s (tests/render.rs checks one when it is there).
if ! command -v ffmpeg >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "install.sh: installing ffmpeg"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends ffmpeg
  else
    echo "install.sh: ffmpeg is missing (capflow render makes no MP4 without it); as root: apt-get install ffmpeg" >&2
  fi
fi

bash browser/install.sh
