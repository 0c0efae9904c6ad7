#!/bin/sh
# The core and simulator tests on every other Python the machine has (3.12, 3.13), each in
# its own .venv-3.X with the base dependencies and the test tools only ('.[dev-core]').
# An interpreter that is absent is named and skipped; a failing test fails the script.
set -e
cd "$(dirname "$0")/.."
TESTS="tests/core tests/backends/sim"
root=$(pyenv root 2>/dev/null || echo "$HOME/.pyenv")
rc=0
for v in 3.12 3.13; do
    py=$(command -v "python$v" || true)
    # (a pyenv shim is on the PATH whether or not it can run that version)
    if [ -n "$py" ] && ! "$py" -c pass >/dev/null 2>&1; then py=; fi
    if [ -z "$py" ]; then
        py=$(ls -d "$root"/versions/"$v"* 2>/dev/null | sort -V | tail -n 1)
        py=${py:+$py/bin/python}
    fi
    if [ -z "$py" ] || [ ! -x "$py" ]; then
        echo "python $v: absent, skipped"
        continue
    fi
    venv=.venv-$v
    if [ ! -f "$venv/.installed" ] || [ pyproject.toml -nt "$venv/.installed" ]; then
        "$py" -m venv "$venv"
        "$venv/bin/python" -m pip install --quiet --upgrade pip
        "$venv/bin/python" -m pip install --quiet -e '.[dev-core]'
        touch "$venv/.installed"
    fi
    echo "python $v: $("$venv/bin/python" --version) ($py)"
    "$venv/bin/python" -m pytest -q -p no:cacheprovider $TESTS || rc=1
done
exit $rc
