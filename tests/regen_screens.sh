#!/bin/sh
# regen_screens.sh - rewrite the committed console screens in tests/screens/
# from the real console (the same scenario as tests/e2e_console.sh, which
# compares against them after masking noise, numbers and axis glyphs).
#
#   make mountlab && tests/regen_screens.sh [path/to/mountlab]
#
# Review the diff (git diff tests/screens) before committing: a screen is an
# expectation, so a change in it should be one you meant.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
MOUNTLAB_BIN=${1:-${MOUNTLAB_BIN:-$here/../mountlab}}
export MOUNTLAB_BIN
REGEN=1 sh "$here/e2e_console.sh"
echo "screens written to $here/screens:"
ls "$here/screens"
