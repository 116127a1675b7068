#!/usr/bin/env bash
# The container, tested as the README uses it (make test-container). From anywhere:
#   scripts/docker_test.sh [--variant bookworm|jazzy] [--no-build]
# --variant bookworm (default): the image on the Debian bookworm base that scripts/make_base_image.sh
#   makes from Debian packages; jazzy: on the official ros:jazzy, which must be pullable.
# 1. a Docker engine: the running one, or, as root where there is none, docker.io from apt and a
#    dockerd of its own (own socket, no bridge, no iptables rules: the builds and the node set use
#    the host's network), stopped at the end; compose v2 or v1, whichever is there (v1 from apt as root);
# 2. the base (bookworm: scripts/make_base_image.sh, kept while its inputs are unchanged) and the
#    image (compose build, with docker's layer cache);
# 3. inside the image: tests/cli and tests/node (and tests/launch on jazzy), on a network of the
#    container's own;
# 4. the README's container lines of that variant through compose: up, exec the health echo, exec
#    the parameter set (the clogging level must change), docker exec of every ehafdi-* tool, stop (the
#    node set ends with status 0 within 5 s), down and up again (the history in the volume
#    survives), docker stop, down.
# Leaves no container, network, volume or engine process it started (the images stay: the cache).
# Where no engine can be had (none and not root, or none installs or starts) it says so in one
# line and exits 0. Progress on stderr, one closing line on stdout.
# Exit status: 0 passed (or skipped so), 1 a step failed (the step is named), 2 bad arguments.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
usage="usage: scripts/docker_test.sh [--variant bookworm|jazzy] [--no-build]"
variant=bookworm build=1
while [ $# -gt 0 ]; do
    case "$1" in
        --variant) case "${2:-}" in bookworm|jazzy) variant="$2"; shift 2 ;;
                       *) echo "docker_test: --variant takes bookworm or jazzy ($usage)" >&2; exit 2 ;; esac ;;
        --no-build) build=; shift ;;
        *) echo "docker_test: unknown argument '$1' ($usage)" >&2; exit 2 ;;
    esac
done

started=$SECONDS
step() { echo "docker_test: [$((SECONDS - started)) s] $*" >&2; }
fail() { echo "docker_test: FAILED: $*" >&2; exit 1; }
logs="$(mktemp -d /tmp/ehafdi-docker-test.XXXXXX)"
cd "$repo"

# the names of this run, apart from a user's containers, history and ROS traffic
case "$variant" in
    bookworm) files=(-f docker/compose.yaml -f docker/compose.bookworm.yaml) ;;
    jazzy) files=(-f docker/compose.yaml) ;;
esac
export COMPOSE_PROJECT_NAME="ehafdi-test-$$"
export EHAFDI_HISTORY_VOLUME="ehafdi_test_history_$$"
export ROS_DOMAIN_ID="${EHAFDI_DOCKER_TEST_DOMAIN:-$((150 + RANDOM % 70))}"
pytest_container="ehafdi-test-$$-pytest"
engine_dir=/run/ehafdi-dockerd      # the socket, pid file, state and log of an engine of our own
engine_pid=
compose_cmd=()
containerd_run_was_there="$([ -e /run/containerd ] && echo 1 || true)"

stop_engine() {
    [ -n "$engine_pid" ] || return 0
    kill -TERM "$engine_pid" 2>/dev/null || true
    for _ in $(seq 1 100); do kill -0 "$engine_pid" 2>/dev/null || break; sleep 0.2; done
    if kill -0 "$engine_pid" 2>/dev/null; then
        step "the engine did not stop within 20 s: SIGKILL"
        kill -KILL "$engine_pid" 2>/dev/null || true
    fi
    step "stopped the Docker engine this run started (pid $engine_pid)"
    engine_pid=
    # the engine leaves its bind mount of the host's network namespace behind
    grep -o " $engine_dir/run/[^ ]*" /proc/mounts | sort -r | while read -r mount; do umount "$mount" 2>/dev/null || true; done
    rm -rf "$engine_dir/run" "$engine_dir/docker.sock" "$engine_dir/dockerd.pid"
    # and containerd's shim socket folder, where it made it
    [ -n "$containerd_run_was_there" ] || rmdir /run/containerd/s /run/containerd 2>/dev/null || true
}
compose() { "${compose_cmd[@]}" "${files[@]}" "$@"; }
cleanup() {
    local status=$?
    set +e
    if [ "${#compose_cmd[@]}" -gt 0 ]; then
        docker rm -f "$pytest_container" >/dev/null 2>&1
        compose down --volumes --timeout 20 >/dev/null 2>&1
        docker volume rm "$EHAFDI_HISTORY_VOLUME" >/dev/null 2>&1
    fi
    stop_engine
    [ "$status" = 0 ] || step "logs of this run: $logs"
}
trap cleanup EXIT
trap 'exit 130' INT TERM
skip() { echo "docker_test: SKIPPED, no Docker engine can be had here: $*"; exit 0; }

# one run at a time on a machine: runs would share the engine and the image names
if command -v flock >/dev/null 2>&1; then
    exec 9>/tmp/ehafdi-docker-test.lock
    flock -n 9 || { step "another docker_test runs on this machine; waiting for it"; flock 9; }
fi

# --- 1. the engine and compose ------------------------------------------------------------------
apt_install() {   # apt_install PACKAGE...: as root, saying so; the package lists updated if needed
    step "installing $* (apt-get install --no-install-recommends $*)"
    local apt=(apt-get -y -q -o DPkg::Lock::Timeout=300)
    DEBIAN_FRONTEND=noninteractive "${apt[@]}" install --no-install-recommends "$@" >"$logs/apt.log" 2>&1 \
        || { DEBIAN_FRONTEND=noninteractive "${apt[@]}" update >>"$logs/apt.log" 2>&1 \
             && DEBIAN_FRONTEND=noninteractive "${apt[@]}" install --no-install-recommends "$@" >>"$logs/apt.log" 2>&1; }
}
have_compose() { docker compose version >/dev/null 2>&1 || command -v docker-compose >/dev/null 2>&1; }

if command -v docker >/dev/null 2>&1 && docker info >/dev/null 2>&1; then
    step "using the running Docker engine ($(docker version -f '{{.Server.Version}}' 2>/dev/null))"
else
    [ "$(id -u)" = 0 ] || skip "no engine reachable (docker info fails) and not root, so none can be started"
    if ! command -v dockerd >/dev/null 2>&1 || ! command -v docker >/dev/null 2>&1; then
        command -v apt-get >/dev/null 2>&1 || skip "no dockerd, and no apt-get to install one"
        # in one go with what the later steps install otherwise: compose v1, mmdebstrap for the base
        packages=(docker.io)
        have_compose || packages+=(docker-compose)
        [ "$variant" = bookworm ] && [ -n "$build" ] && ! command -v mmdebstrap >/dev/null 2>&1 && packages+=(mmdebstrap)
        apt_install "${packages[@]}" || skip "apt-get install ${packages[*]} failed ($logs/apt.log)"
    fi
    mkdir -p "$engine_dir"
    if [ -f "$engine_dir/dockerd.pid" ] && kill -0 "$(cat "$engine_dir/dockerd.pid")" 2>/dev/null; then
        engine_pid="$(cat "$engine_dir/dockerd.pid")"      # a run that was killed left ours running
        step "using the engine an earlier run left (pid $engine_pid); stopping it at the end"
    else
        step "starting a Docker engine: dockerd $(dockerd --version | sed 's/^Docker version \([^,]*\).*/\1/'), socket $engine_dir/docker.sock, no bridge, no iptables rules"
        # 9>&-: the engine must not hold this run's lock
        dockerd --host "unix://$engine_dir/docker.sock" --pidfile "$engine_dir/dockerd.pid" \
            --exec-root "$engine_dir/run" --bridge=none --iptables=false --ip6tables=false \
            >"$engine_dir/dockerd.log" 2>&1 </dev/null 9>&- &
        engine_pid=$!
    fi
    export DOCKER_HOST="unix://$engine_dir/docker.sock"
    for _ in $(seq 1 150); do
        docker info >/dev/null 2>&1 && break
        kill -0 "$engine_pid" 2>/dev/null || break
        sleep 0.2
    done
    if ! docker info >/dev/null 2>&1; then
        reason="$(tail -1 "$engine_dir/dockerd.log" 2>/dev/null | cut -c1-200)"
        stop_engine >/dev/null 2>&1
        skip "dockerd did not start: $reason ($engine_dir/dockerd.log)"
    fi
    step "engine ready (pid $engine_pid, $(docker info -f '{{.Driver}}') storage)"
fi

if docker compose version >/dev/null 2>&1; then
    compose_cmd=(docker compose)
elif command -v docker-compose >/dev/null 2>&1; then
    compose_cmd=(docker-compose)
elif [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    apt_install docker-compose || fail "apt-get install docker-compose failed ($logs/apt.log)"
    compose_cmd=(docker-compose)
else
    fail "no compose: neither the docker compose plugin (v2) nor docker-compose (v1)"
fi
compose_version="$("${compose_cmd[@]}" version --short 2>/dev/null || "${compose_cmd[@]}" version | head -1)"
step "compose: ${compose_cmd[*]} $compose_version"

# --- 2. the base and the image --------------------------------------------------------------------
image="$(compose config | sed -n 's/^ *image: *//p' | head -1)"
[ -n "$image" ] || fail "compose config names no image"
if [ -n "$build" ]; then
    if [ "$variant" = bookworm ]; then
        step "the base image: scripts/make_base_image.sh"
        base_started=$SECONDS
        scripts/make_base_image.sh >"$logs/base.txt" 2>"$logs/base.log" \
            || { tail -20 "$logs/base.log" >&2; fail "scripts/make_base_image.sh"; }
        base_seconds=$((SECONDS - base_started))
        step "  $(cat "$logs/base.txt")"
    else
        python3 scripts/docker_context.py >/dev/null 2>"$logs/context.log" \
            || { cat "$logs/context.log" >&2; fail "scripts/docker_context.py"; }
    fi
    step "building $image (compose build; log $logs/build.log)"
    build_started=$SECONDS
    compose build </dev/null >"$logs/build.log" 2>&1 || { tail -40 "$logs/build.log" >&2; fail "compose build"; }
    build_seconds=$((SECONDS - build_started))
    step "  built $image in $build_seconds s"
fi
docker image inspect "$image" >/dev/null 2>&1 || fail "no image $image (build it: drop --no-build)"
size_mb=$(( $(docker image inspect -f '{{.Size}}' "$image") / 1000000 ))

# --- 3. the tests inside the image ----------------------------------------------------------------
# in make test's order (pytest tests: cli, launch, node)
suites=(tests/cli)
[ "$variant" = jazzy ] && suites+=(tests/launch)
suites+=(tests/node)
step "${suites[*]} inside $image, on a network of the container's own"
# --init: the orphans that the process tests make are reaped, as on a machine; Fast DDS's shared memory
docker run --name "$pytest_container" --init --network none --shm-size 512m -e PYTHONDONTWRITEBYTECODE=1 \
    "$image" python3 -m pytest -p no:cacheprovider -q -rfEs "${suites[@]}" </dev/null >"$logs/pytest.log" 2>&1 \
    || { tail -60 "$logs/pytest.log" >&2; fail "the tests in the image (log $logs/pytest.log)"; }
docker rm "$pytest_container" >/dev/null
counts="$(grep -E '[0-9]+ passed' "$logs/pytest.log" | tail -1 | sed 's/=//g; s/^ *//; s/ *$//')"
step "  $counts"

# --- 4. the README's container lines --------------------------------------------------------------
readme_prefix="docker compose ${files[*]} "
mapfile -t lines < <(python3 - "$readme_prefix" <<'EOF'
import re, sys
prefix = sys.argv[1]
for block in re.findall(r"^```[a-z]*\n(.*?)^```", open("README.md").read(), flags=re.S | re.M):
    for line in block.splitlines():
        line = re.split(r"\s+#", line, maxsplit=1)[0].strip()
        if line.startswith(prefix) and not line[len(prefix):].startswith("-f "):   # this variant's only
            print(line)
EOF
)
line_for() {   # line_for PATTERN: the README line of this variant that matches
    local line
    for line in "${lines[@]}"; do [[ "$line" =~ $1 ]] && { echo "$line"; return 0; }; done
    echo "README.md gives no line '${readme_prefix}...' that matches '$1'"
    return 1
}
up_line="$(line_for ' up ')" && echo_line="$(line_for ' exec .* topic echo ')" \
    && set_line="$(line_for ' exec .* param set ')" && stop_line="$(line_for ' stop$')" \
    && down_line="$(line_for ' down$')" || fail "$up_line$echo_line$set_line$stop_line$down_line"

# As run here: compose v1 or v2, as found; exec with -T (there is no terminal here, and compose v1
# would ask for one); the echo with --once, since without a terminal no Ctrl-C reaches it.
as_run() {   # as_run LINE: the array cmd, the README line as this run gives it
    local word words
    cmd=("${compose_cmd[@]}")
    read -r -a words <<<"${1#"docker compose "}"
    for word in "${words[@]}"; do
        cmd+=("$word")
        [ "$word" = exec ] && cmd+=(-T)
    done
    return 0
}
health_level() {   # health_level FILE: the clogging level of the first health message in FILE
    sed -n '/^clogging:/{n;s/^ *level: *\([0-9]*\).*/\1/p;q}' "$1"
}
wait_for_health() {   # wait_for_health SECONDS [LEVEL]: the echo line until a health (of that clogging level) shows
    local until=$((SECONDS + $1)) level
    as_run "$echo_line"
    while [ $SECONDS -lt $until ]; do
        timeout 60 "${cmd[@]}" --once </dev/null >"$logs/echo.txt" 2>&1 || true
        level="$(health_level "$logs/echo.txt")"
        if [ -n "$level" ] && { [ -z "${2:-}" ] || [ "$level" = "$2" ]; }; then return 0; fi
        sleep 1
    done
    cat "$logs/echo.txt" >&2
    return 1
}
history_rows() {   # history_rows FILE: the diagnosis history as ehafdi-history exports it, from inside
    compose exec -T eha-fdi ehafdi-history --actuator eha --out - </dev/null >"$1" 2>"$logs/history.err" \
        || { cat "$logs/history.err" >&2; fail "exec eha-fdi ehafdi-history"; }
    echo $(( $(wc -l <"$1") - 1 ))
}
stop_and_check() {   # stop_and_check WHAT COMMAND...: the node set must stop within 5 s, every node with status 0
    local what="$1" container t0 code finished
    shift
    container="$(compose ps -q eha-fdi)"
    [ -n "$container" ] || fail "$what: no container of eha-fdi"
    t0=$(date +%s%N)
    "$@" </dev/null >"$logs/stop.txt" 2>&1 || { cat "$logs/stop.txt" >&2; fail "$what"; }
    stop_ms="$(( ($(date +%s%N) - t0) / 1000000 ))"
    code="$(docker inspect -f '{{.State.ExitCode}}' "$container")"
    docker logs "$container" >"$logs/node-set.txt" 2>&1
    [ "$code" = 0 ] || { tail -30 "$logs/node-set.txt" >&2; fail "$what: the node set exited with status $code"; }
    [ "$stop_ms" -le 5000 ] || fail "$what: took $stop_ms ms, more than 5 s"
    if [ "$variant" = jazzy ]; then    # the launch reports each node
        finished="$(grep -c 'process has finished cleanly' "$logs/node-set.txt" || true)"
        [ "$finished" -eq 3 ] || { tail -40 "$logs/node-set.txt" >&2; fail "$what: $finished of 3 nodes finished cleanly"; }
        ! grep -q 'escalating to' "$logs/node-set.txt" || fail "$what: a node needed SIGTERM or SIGKILL"
    fi
    return 0
}
run_readme_line() {   # run_readme_line LINE: run it once, fail if it fails
    as_run "$1"
    "${cmd[@]}" </dev/null >"$logs/line.txt" 2>&1 || { tail -20 "$logs/line.txt" >&2; fail "$1"; }
}

step "the README's lines through ${compose_cmd[*]} (ROS_DOMAIN_ID $ROS_DOMAIN_ID, project $COMPOSE_PROJECT_NAME)"
run_readme_line "$up_line"
wait_for_health 120 || fail "$echo_line: no health within 120 s"
before_level="$(health_level "$logs/echo.txt")"
step "  $echo_line: health shown (clogging level $before_level)"

as_run "$set_line"
for _ in $(seq 1 10); do     # again while the graph does not know the node yet
    timeout 60 "${cmd[@]}" </dev/null >"$logs/set.txt" 2>&1 || true
    grep -q 'Node not found' "$logs/set.txt" || break
    sleep 2
done
grep -q 'Set parameter successful' "$logs/set.txt" || { cat "$logs/set.txt" >&2; fail "$set_line: not successful"; }
value="${set_line##* }"
want_level="$(python3 -c "v = float('$value'); print(0 if v < 5 else 1 if v < 10 else 2 if v < 15 else 3)")"
[ "$want_level" != "$before_level" ] || fail "$set_line: sets the level the node set shows already ($before_level)"
wait_for_health 30 "$want_level" || fail "$set_line: the clogging level did not become $want_level within 30 s"
step "  $set_line: successful, the clogging level went $before_level -> $want_level"

# docker exec itself (compose exec is the same call, a second slower per tool with compose v1)
container="$(compose ps -q eha-fdi)"
mapfile -t tools < <(docker exec "$container" ls /usr/local/bin </dev/null | grep -E '^(ehafdi-.*|ros2)$' || true)
[ "${#tools[@]}" -gt 0 ] || fail "no ehafdi-* tool in the image's /usr/local/bin"
for tool in "${tools[@]}"; do
    docker exec "$container" "$tool" --help </dev/null >"$logs/tool.txt" 2>&1 \
        || { cat "$logs/tool.txt" >&2; fail "docker exec <container> $tool --help"; }
done
step "  docker exec finds every tool: ${tools[*]}"

rows_before="$(history_rows "$logs/history-1.csv")"
as_run "$stop_line"
stop_and_check "$stop_line" "${cmd[@]}"
compose_stop_ms=$stop_ms
step "  $stop_line: the node set stopped in $stop_ms ms, status 0"

run_readme_line "$down_line"
run_readme_line "$up_line"
wait_for_health 120 || fail "$echo_line: no health within 120 s after down and up"
sleep 3      # a few diagnoses more
rows_after="$(history_rows "$logs/history-2.csv")"
[ "$rows_before" -gt 0 ] && [ "$rows_after" -gt "$rows_before" ] \
    && [ "$(sed -n 2p "$logs/history-1.csv")" = "$(sed -n 2p "$logs/history-2.csv")" ] \
    || fail "the history did not survive down and up: $rows_before rows before, $rows_after after"
step "  down, up: the history kept its $rows_before diagnoses (now $rows_after)"

stop_and_check "docker stop" docker stop "$(compose ps -q eha-fdi)"
docker_stop_ms=$stop_ms
step "  docker stop: the node set stopped in $stop_ms ms, status 0"
run_readme_line "$down_line"

echo "docker_test: passed: $image ($variant, $size_mb MB${build_seconds:+, built in $build_seconds s}${base_seconds:+, base $base_seconds s}); in the image: $counts; compose $compose_version: up, echo, param set (clogging level $before_level -> $want_level), compose stop $compose_stop_ms ms and docker stop $docker_stop_ms ms with status 0, the history kept over down and up ($rows_before -> $rows_after rows)"
