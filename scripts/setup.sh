#!/usr/bin/env bash
# Create .venv (if missing) and install mca_gym, its SB3 baselines and the test tools into it,
# at the exact versions of constraints.txt (re-made by scripts/lock.sh), one line per stage.
#
# torch comes first, as a CPU build: a bare `torch` requirement makes pip pull a CUDA build of
# several GB. MCA_TORCH_SPEC overrides what is installed (for example "torch" for your own
# build); elsewhere, PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu gives CPU wheels.
# MCA_EXTRAS picks the extras (default "dev"; "dev,video" adds what RecordVideo needs, and
# "dev,ray" Ray/RLlib), pinned by the same file.
set -euo pipefail
cd "$(dirname "$0")/.."
python_bin=${PYTHON:-python3}
torch_spec=${MCA_TORCH_SPEC:-torch==2.13.0}
extras=${MCA_EXTRAS:-dev}
start=$SECONDS
say() { echo "[setup $((SECONDS - start))s] $*"; }

if [ -x .venv/bin/python ]; then
  say "1/4 using the existing .venv"
else
  say "1/4 creating .venv with $("$python_bin" --version 2>&1)"
  "$python_bin" -m venv .venv
fi
pip=(.venv/bin/python -m pip install -qq -c constraints.txt)
if .venv/bin/python -c "import torch" 2>/dev/null; then
  say "2/4 torch $(.venv/bin/python -c 'import torch; print(torch.__version__)') already installed"
else
  say "2/4 installing $torch_spec (CPU build)"
  "${pip[@]}" "$torch_spec"
fi
say "3/4 installing mca-gym[$extras] at the versions of constraints.txt"
"${pip[@]}" -e ".[$extras]"
say "4/4 checking the install"
.venv/bin/python -c "import gymnasium, mca_gym, numpy, torch; print(f'[setup] ready: mca_gym {mca_gym.__version__}, gymnasium {gymnasium.__version__}, numpy {numpy.__version__}, torch {torch.__version__}')"
say "done"
