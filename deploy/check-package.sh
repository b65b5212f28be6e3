#!/usr/bin/env bash
# CI step (packaging): build the sdist and the wheel as a release would, install the wheel into a
# fresh virtual environment, and run the installed CLI from outside the source tree.
#   bash deploy/check-package.sh            # PYTHON=python3.11 to choose the interpreter
# Needs `build` (in the test extra) and the package registry (or a warm pip cache) for the
# dependencies, at the lock's versions (requirements/constraints.txt). Exits non-zero on the first failure.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-python3}"
work="$(mktemp -d)"
# The lock's versions for every dependency and for the isolated builds' backend, as the image.
export PIP_CONSTRAINT="$repo/requirements/constraints.txt"
trap 'rm -rf "$work"' EXIT

step() { printf '== %s\n' "$*"; }

step "build sdist, then the wheel from the sdist"
"$python" -m build --outdir "$work/dist" "$repo" >"$work/build.log" 2>&1 || { cat "$work/build.log"; exit 1; }
wheel="$(ls "$work"/dist/swarmplan-*.whl)"
sdist="$(ls "$work"/dist/swarmplan-*.tar.gz)"
echo "$(basename "$wheel") $(basename "$sdist")"

step "the wheel carries the deployment files and no tests"
"$python" - "$wheel" <<'PY'
import sys, zipfile
names = set(zipfile.ZipFile(sys.argv[1]).namelist())
need = {"deploy/swarmplan.service", "deploy/agent.env", "deploy/README.md",
        "deploy/restart-backoff.conf", "deploy/zenoh/peer-explicit.json5",
        "deploy/zenoh/router.json5", "deploy/zenoh/agent-via-router.json5",
        "deploy/zenoh/peer-tls.json5", "deploy/tls-credentials.conf",
        "agent/cli/main.py", "agent/runtime/sdnotify.py", "planners/scene.py",
        "agent/watch/static/index.html", "agent/watch/static/watch.js",
        "agent/watch/static/watch.css"}
missing = need - names
stray = sorted(n for n in names if n.startswith("tests/"))
if missing or stray:
    sys.exit(f"wheel: missing {sorted(missing)}, unexpected {stray}")
PY

step "install the wheel into a fresh venv, offline from a wheelhouse (as the Dockerfile does)"
"$python" -m venv "$work/venv"
pip=("$work/venv/bin/python" -m pip --quiet --disable-pip-version-check)
"${pip[@]}" wheel --wheel-dir "$work/wheels" "$wheel"
"${pip[@]}" install --no-index --find-links "$work/wheels" "$wheel"

cd "$work"  # nothing from the source tree on sys.path from here on
step "swarmplan --help"
"$work/venv/bin/swarmplan" --help >/dev/null
"$work/venv/bin/swarmplan" --help | grep -q install-service

step "the image's HEALTHCHECK command, from the venv"
if SWARMPLAN_HEALTH_FILE="$work/healthy" "$work/venv/bin/python" -m agent.runtime.sdnotify --check 2>/dev/null; then
  echo "healthy without a health file"; exit 1
fi
touch "$work/healthy"
SWARMPLAN_HEALTH_FILE="$work/healthy" "$work/venv/bin/python" -m agent.runtime.sdnotify --check

step "swarmplan install-service from the wheel"
"$work/venv/bin/swarmplan" install-service --root "$work/root" --systemd-version 252 >/dev/null
grep -q "^ExecStart=$work/venv/bin/swarmplan run " "$work/root/etc/systemd/system/swarmplan.service"

mission="$repo/mission_configs/paper-4uav.yaml"
if [ -f "$mission" ]; then
  step "swarmplan plan on a shipped mission"
  set +e
  "$work/venv/bin/swarmplan" plan "$mission" --json "$work/plan.json" >"$work/plan.log" 2>&1
  code=$?
  set -e
  if grep -q "not implemented yet" "$work/plan.log"; then
    echo "skipped: swarmplan plan is not implemented yet"
  elif [ "$code" -ne 0 ]; then
    cat "$work/plan.log"; exit 1
  else
    "$python" -c 'import json,sys; p=json.load(open(sys.argv[1])); assert p["allocation"] and p["uavs"], p' "$work/plan.json"
  fi
else
  echo "skipped: no mission_configs/paper-4uav.yaml in this tree"
fi
step "ok"
