#!/usr/bin/env bash
# Re-make constraints.txt: resolve `.[dev,video,ray,tune]` afresh in a throwaway venv and pin every package.
#
# scripts/setup.sh installs with `pip install -c constraints.txt`, so every fresh setup gets these
# exact versions (and a leaderboard entry records them); a constraint only applies to a package
# that is installed, so the default setup (`.[dev]`) installs no video or Ray package. The extras
# are resolved together so that they agree: RLlib pins an exact gymnasium release, and that is
# the gymnasium of every setup. torch is left out: setup.sh installs it first from MCA_TORCH_SPEC
# (default torch==2.13.0, the CPU build).
#
#   bash scripts/lock.sh            # then review `git diff constraints.txt` and commit it
set -euo pipefail
cd "$(dirname "$0")/.."
python_bin=${PYTHON:-python3}
torch_spec=${MCA_TORCH_SPEC:-torch==2.13.0}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "[lock] resolving .[dev,video,ray,tune] in a fresh venv (torch: $torch_spec)"
"$python_bin" -m venv "$tmp/venv"
"$tmp/venv/bin/python" -m pip install -qq "$torch_spec"
"$tmp/venv/bin/python" -m pip install -qq ".[dev,video,ray,tune]"
{
  echo "# Exact versions for scripts/setup.sh (pip install -c constraints.txt); made by scripts/lock.sh."
  echo "# torch is installed first by setup.sh (MCA_TORCH_SPEC, default torch==2.13.0, CPU build)."
  "$tmp/venv/bin/python" -m pip freeze --all | grep -v -i -E '^(mca-gym|mca_gym|torch|pip|setuptools|wheel)[=@ ]' | LC_ALL=C sort -f
} > constraints.txt
echo "[lock] wrote constraints.txt ($(grep -c '==' constraints.txt) pins)"
