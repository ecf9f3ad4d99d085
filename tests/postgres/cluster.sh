# Sourced by tests/postgres/run.sh: a throw-away PostgreSQL cluster in a
# directory of its own on a free loopback port, stopped and removed at exit.
#
#   source tests/postgres/cluster.sh
#   start_cluster        # sets PG_URL (a database tests may make schemas in)
#                        # and PG_CTL (its pg_ctl: `$PG_CTL stop`, `$PG_CTL start`)

PG_DIR=
PG_BIN=
PG_CTL=
# Runs a PostgreSQL program as a user it accepts (it refuses root).
as_pg_user() {
  if [ "$(id -u)" -eq 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi
}
stop_cluster() {
  if [ -n "$PG_DIR" ] && [ -f "$PG_DIR/data/postmaster.pid" ]; then
    as_pg_user "$PG_BIN/pg_ctl" -D "$PG_DIR/data" -m immediate stop >/dev/null 2>&1 || true
  fi
  if [ -n "$PG_DIR" ]; then rm -rf "$PG_DIR"; fi
}

# The newest installed server's bin directory (Debian keeps it off PATH).
pg_bin_dir() {
  local initdb
  initdb=$(ls -d /usr/lib/postgresql/*/bin/initdb 2>/dev/null | sort -V | tail -1)
  if [ -z "$initdb" ]; then initdb=$(command -v initdb || true); fi
  [ -n "$initdb" ] && dirname "$(readlink -f "$initdb")"
}

start_cluster() {
  PG_BIN=$(pg_bin_dir) || { echo "PostgreSQL is not installed: run $0 --install" >&2; return 1; }
  PG_DIR=$(mktemp -d /tmp/travd-pg.XXXXXX)
  if [ "$(id -u)" -eq 0 ]; then chown postgres "$PG_DIR"; fi
  local port
  port=$(python3 -c "import socket; s = socket.socket(); s.bind(('127.0.0.1', 0)); print(s.getsockname()[1])")
  as_pg_user "$PG_BIN/initdb" -D "$PG_DIR/data" -A trust -U travd -E UTF8 >"$PG_DIR/initdb.log" 2>&1 ||
    { cat "$PG_DIR/initdb.log" >&2; return 1; }
  # In the cluster's own settings, so that a plain `pg_ctl start` (the
  # outage tests' restart) brings it back as it was. fsync stays on: the
  # tests check durability, and the cluster is small.
  printf "port = %s\nunix_socket_directories = '%s'\nlisten_addresses = '127.0.0.1'\nmax_connections = 200\n" \
    "$port" "$PG_DIR" >> "$PG_DIR/data/postgresql.conf"
  PG_CTL="$PG_BIN/pg_ctl -D $PG_DIR/data -l $PG_DIR/server.log -w -t 60"
  if [ "$(id -u)" -eq 0 ]; then PG_CTL="runuser -u postgres -- $PG_CTL"; fi
  $PG_CTL start >/dev/null || { cat "$PG_DIR/server.log" >&2; return 1; }
  PG_URL="postgres://travd@127.0.0.1:$port/postgres"
  echo "postgres: throw-away cluster at $PG_URL ($("$PG_BIN/postgres" --version))" >&2
}
