#!/usr/bin/env bash
# The demo: the three nodes on one executor with the live health state (placeholder, finished by the lead).
set -eo pipefail
# shellcheck disable=SC1091
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
exec ehafdi-stack --demo "$@"
