#!/usr/bin/env bash
# Installs the Debian packages the set-up needs, only those that are missing (fast no-op otherwise).
#   tools/ensure_system_deps.sh [PYTHON]
# PYTHON (default python3.11) is the interpreter the venv is made from: it needs venv + ensurepip and
# Python.h (rosidl_generator_py compiles C extensions against it).
set -euo pipefail

python="${1:-python3.11}"
missing=()

for tool in cmake:cmake g++:g++ make:make; do
  command -v "${tool%%:*}" >/dev/null 2>&1 || missing+=("${tool##*:}")
done

if ! command -v "$python" >/dev/null 2>&1; then
  missing+=(python3.11 python3.11-venv python3.11-dev)
elif ! "$python" - <<'PY' 2>/dev/null; then
import ensurepip, os, sysconfig, venv  # noqa: F401
assert os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h"))
PY
  # Only Debian's own interpreter can be fixed with apt; others (pyenv) ship both.
  case "$(command -v "$python")" in
    /usr/bin/*|/bin/*) missing+=(python3.11-venv python3.11-dev) ;;
    *) echo "error: $python lacks venv/ensurepip or Python.h" >&2; exit 1 ;;
  esac
fi

if ((${#missing[@]})); then
  echo "installing Debian packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# Debian's chromium for the plan viewer's headless-browser test (test/visualization). Optional: the
# product works without it and that test skips, so a failed install warns instead of failing set-up.
if ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
  echo "installing Debian package: chromium (for the viewer's browser test)"
  export DEBIAN_FRONTEND=noninteractive
  { apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium; } \
    || echo "warning: chromium could not be installed; the viewer's browser test will skip" >&2
fi
