#!/usr/bin/env bash
# The main job: the three nodes on one executor, growing faults injected, the live health state shown.
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
exec ehafdi-stack --demo "$@"
