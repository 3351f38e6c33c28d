#!/bin/sh
# bench.sh - `make bench`: mountlab's figures beside the scipy peer, one table.
set -eu
./mountlab bench "$@"
