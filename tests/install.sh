#!/usr/bin/env bash
# Installs what the tests need beyond the Rust toolchain: Mesa's software Vulkan for the pictures
# (tests/render.rs: wgpu finds the llvmpipe adapter on a machine without a GPU), ffmpeg for capflow render's MP4s,
# Slurm and munge for the cluster test (tests/slurm.rs starts a one-node Slurm itself), then the browser test's
# Chromium and playwright-core (tests/browser/install.sh). Idempotent; apt needs root, and without it this says
# what to run.
set -euo pipefail
cd "$(dirname "$0")"

# apt_install WHAT REQUIRED PACKAGE...: installs the packages as root; otherwise says what to run, and fails when
# REQUIRED is "required".
apt_install() {
  local what=$1 required=$2
  shift 2
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "install.sh: installing $what ($*)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@"
  else
    echo "install.sh: $what is missing; as root: apt-get install $*" >&2
    [ "$required" = required ] && exit 1
  fi
  return 0
}

# grep -c reads all of ldconfig's output: grep -q would close the pipe early and fail the pipeline.
if ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 && ldconfig -p | grep -c libvulkan.so.1 >/dev/null; then
  echo "install.sh: Mesa's software Vulkan is installed"
else
  apt_install "Mesa's software Vulkan" required mesa-vulkan-drivers libvulkan1
fi

if command -v ffmpeg >/dev/null 2>&1; then
  echo "install.sh: ffmpeg is installed"
else
  # Optional: without it capflow render makes no MP4 and says so.
  apt_install ffmpeg optional ffmpeg
fi

if [ -x /usr/sbin/slurmctld ] && [ -x /usr/sbin/slurmd ] && [ -x /usr/sbin/munged ]; then
  echo "install.sh: Slurm and munge are installed"
else
  apt_install "Slurm and munge" required slurm-wlm munge
fi

bash browser/install.sh
