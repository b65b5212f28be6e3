#!/usr/bin/env bash
# Print requirements/constraints.txt as uv.lock implies it (make lock writes it, make lint
# compares): the lock's versions for plain pip, plus the build backend's pins.
#   UV=.venv/bin/uv bash requirements/export.sh
set -euo pipefail
cd "$(dirname "$0")/.."
echo "# Generated from uv.lock by 'make lock': the lock's versions for plain pip, as constraints"
echo "# (pip install -c requirements/constraints.txt ...; PIP_CONSTRAINT for isolated builds)."
"${UV:-uv}" export --quiet --frozen --all-extras --no-dev --no-emit-project --no-hashes \
  --no-header --no-annotate
# The build backend of pyproject's [tool.uv] build-constraint-dependencies, for pip's builds.
python3 - <<'PY'
import re
text = open("pyproject.toml").read()
block = re.search(r"build-constraint-dependencies = \[(.*?)\]", text, re.S).group(1)
for pin in re.findall(r'"([^"]+)"', block):
    print(pin)
PY
