#!/usr/bin/env bash
# Installs what the browser test (tests/browser.rs) needs: Debian's Chromium at /usr/bin/chromium and the pinned
# playwright-core in tests/browser/node_modules. Idempotent: each step runs only when its result is missing or
# older than what it is made from, so .ci/run and a developer can call it every time.
# Chromium comes from apt, which needs root; without root it says what to run and fails.
set -euo pipefail
cd "$(dirname "$0")"

if [ ! -x /usr/bin/chromium ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "install.sh: installing Debian's chromium"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium
  else
    echo "install.sh: /usr/bin/chromium is missing; as root: apt-get install chromium" >&2
    exit 1
  fi
fi
/usr/bin/chromium --version

if ! command -v npm >/dev/null 2>&1; then
  echo "install.sh: npm is missing; install Node 20 and npm (Debian: apt-get install nodejs npm)" >&2
  exit 1
fi
# npm ci writes node_modules/.package-lock.json last: its absence means no install or a broken one, and a lock
# file newer than it means the pinned versions changed since.
if [ ! -f node_modules/.package-lock.json ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
  npm ci --no-audit --no-fund
else
  echo "install.sh: node_modules is up to date with package-lock.json"
fi
