#!/usr/bin/env bash
# `ltrmpc load --resume` against a real failure: PostgreSQL (initdb into a temp dir, a free port),
# two `ltrmpc-server` replicas sharing it with --persist-sessions-every K, the built `ltrmpc`
# binary running the load over both URLs (every session opens on A, the first), replica A killed
# with SIGKILL once a session's persisted progress (the store's sessions.next_sequence) passes a
# quarter of the steps. Prints the load's report and exits with the load's status (non-zero when
# a step was lost, duplicated or failed); a load that passed must also show a session resumed
# mid-run, else the script fails (the kill missed the run). `.ci/run` runs it.
#
# Usage: scripts/load_resume_sigkill.sh [K] [SESSIONS] [STEPS] [extra `ltrmpc load` flags...]
# Needs: `cargo build [--profile test] -p ltrmpc-client --bin ltrmpc -p ltrmpc-server --bin ltrmpc-server`,
# PostgreSQL's binaries (apt-get install postgresql). Run as root it runs PostgreSQL as `postgres`.
set -euo pipefail
K=${1:-4}
SESSIONS=${2:-16}
STEPS=${3:-2000}
shift $(($# < 3 ? $# : 3))
BIN="${CARGO_TARGET_DIR:-$(dirname "$0")/../target}/debug"
PG=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)
D=$(mktemp -d)
as_pg() { if [ "$(id -u)" = 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi; }
[ "$(id -u)" = 0 ] && chown -R postgres "$D"
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
cleanup() {
    for r in a b; do [ -f "$D/$r.pid" ] && kill -9 "$(cat "$D/$r.pid")" 2>/dev/null || true; done
    [ -f "$D/pg/postmaster.pid" ] && kill -QUIT "$(head -1 "$D/pg/postmaster.pid")" 2>/dev/null || true
    sleep 0.5
    rm -rf "$D"
}
trap cleanup EXIT
as_pg "$PG/initdb" -U ltrmpc --auth=trust -D "$D/pg" >/dev/null
PGPORT=$(free_port)
as_pg "$PG/postgres" -D "$D/pg" -p "$PGPORT" -k "$D" -c listen_addresses=127.0.0.1 >"$D/pg.log" 2>&1 &
until "$PG/pg_isready" -h 127.0.0.1 -p "$PGPORT" -U ltrmpc >/dev/null; do sleep 0.1; done
STORE="postgres://ltrmpc@127.0.0.1:$PGPORT/postgres"
replica() {
    mkdir -p "$D/$1"
    "$BIN/ltrmpc-server" --addr 127.0.0.1:0 --data-dir "$D/$1" --store "$STORE" \
        --persist-sessions-every "$K" >"$D/$1.out" 2>/dev/null &
    echo $! >"$D/$1.pid"
    until grep -qs "listening on" "$D/$1.out"; do sleep 0.05; done
    sed -n 's/^listening on //p' "$D/$1.out" | head -1
}
A=$(replica a)
B=$(replica b)
echo "replicas A $A, B $B (--persist-sessions-every $K), store $STORE"
set +e
"$BIN/ltrmpc" --server "http://$A" --server "http://$B" load --resume --no-schedule \
    --sessions "$SESSIONS" --steps "$STEPS" "$@" >"$D/load.out" 2>&1 &
LOAD=$!
QUARTER=$((STEPS / 4))
progress() {
    "$PG/psql" -h 127.0.0.1 -p "$PGPORT" -U ltrmpc -d postgres -tAc \
        "SELECT coalesce(max(next_sequence), 0) FROM sessions" 2>/dev/null || echo 0
}
DEADLINE=$((SECONDS + 120))
until [ "$(progress)" -gt "$QUARTER" ] 2>/dev/null; do
    if [ $SECONDS -gt $DEADLINE ] || ! kill -0 "$LOAD" 2>/dev/null; then
        echo "error: the load did not pass step $QUARTER of a session" >&2
        exit 1
    fi
    sleep 0.05
done
kill -9 "$(cat "$D/a.pid")" && echo "SIGKILL replica A (a session past step $QUARTER)"
wait "$LOAD"
STATUS=$?
cat "$D/load.out"
echo "ltrmpc exit status: $STATUS"
[ $STATUS = 0 ] || exit $STATUS
if ! grep -Eq "^resumed: .*, [1-9][0-9]* of them mid-run" "$D/load.out"; then
    echo "error: no session was resumed mid-run (the kill came after the load)" >&2
    exit 1
fi
