#!/usr/bin/env bash
# Run a command on a one-node SLURM cluster stood up on this machine, then take the cluster down.
#
#   scripts/slurm_cluster.sh CMD [ARGS ...]     (make test-slurm: CMD is `pytest -m slurm`)
#
# Why a real cluster: the submitit launcher talks to sbatch, squeue, sacct and scancel, so only
# real daemons test it. Installs what is missing with apt-get (slurm-wlm, munge, and slurmdbd
# with MariaDB, because submitit learns that a job died from sacct, which needs accounting),
# without letting apt start any service. Everything else lives in a fresh private directory:
# its own munge key and socket, slurm.conf for this host's real CPUs and memory (from
# `slurmd -C`), free ports, a throwaway database. The daemons run in the foreground as children
# of this script; on exit, whatever the command's status or a signal, the jobs left are
# cancelled and exactly those daemons are stopped. The command's exit status is passed on.
# Needs root and, where something is missing, apt-get; otherwise one line and exit 1.
set -euo pipefail

say() { echo "slurm_cluster: $*" >&2; }
die() {
    say "$*"
    exit 1
}

[ $# -gt 0 ] || die "usage: scripts/slurm_cluster.sh CMD [ARGS ...]"
[ "$(id -u)" -eq 0 ] || die "cannot run: needs root to install and start the SLURM daemons (run as root, e.g. in CI)"

# --- install what is missing, with no service started by apt -------------------------------
declare -A PACKAGE_OF=(
    [munged]=munge [slurmctld]=slurm-wlm [slurmd]=slurm-wlm [sinfo]=slurm-wlm
    [slurmdbd]=slurmdbd [mariadbd]=mariadb-server [mariadb-install-db]=mariadb-server
)
missing=()
for exe in "${!PACKAGE_OF[@]}"; do
    PATH="$PATH:/usr/sbin:/sbin" command -v "$exe" >/dev/null || missing+=("${PACKAGE_OF[$exe]}")
done
if [ ${#missing[@]} -gt 0 ]; then
    mapfile -t missing < <(printf '%s\n' "${missing[@]}" | sort -u)
    command -v apt-get >/dev/null || die "cannot run: ${missing[*]} missing and no apt-get to install them"
    say "installing ${missing[*]} with apt-get"
    policy=/usr/sbin/policy-rc.d # tells invoke-rc.d / deb-systemd-invoke not to start services
    own_policy=0
    if [ ! -e "$policy" ]; then
        printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod 755 "$policy" && own_policy=1
    fi
    status=0
    {
        apt-get update -qq &&
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
    } >/tmp/slurm_cluster-apt.log 2>&1 || status=$?
    [ "$own_policy" -eq 1 ] && rm -f "$policy"
    [ "$status" -eq 0 ] || die "cannot run: apt-get install ${missing[*]} failed (log: /tmp/slurm_cluster-apt.log)"
fi
export PATH="$PATH:/usr/sbin:/sbin"

# --- the cluster's private directory, ports and config ---------------------------------------
STATE=$(mktemp -d /tmp/corridor-slurm.XXXXXX)
chmod 755 "$STATE"
PIDS=()    # daemons started here, in start order
NAMES=()

CMD_PID=""

stop_daemons() {
    local status=$? i pid
    trap - EXIT INT TERM
    if [ -n "$CMD_PID" ] && kill -0 "$CMD_PID" 2>/dev/null; then
        # Interrupted: the command and every process it started stop first.
        kill -TERM -- "-$CMD_PID" 2>/dev/null || true
        wait "$CMD_PID" 2>/dev/null || true
    fi
    if [[ " ${NAMES[*]} " == *" slurmctld "* ]]; then
        # Jobs outlive slurmd (slurmstepd detaches), so cancel them and wait until they are gone.
        timeout 10 scancel --user=root >/dev/null 2>&1 || true
        for _ in $(seq 40); do
            [ -z "$(timeout 5 squeue -h -o %A 2>/dev/null)" ] && break
            sleep 0.5
        done
    fi
    for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
        pid=${PIDS[$i]}
        kill -TERM "$pid" 2>/dev/null || continue
        for _ in $(seq 100); do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.1
        done
        if kill -0 "$pid" 2>/dev/null; then
            say "${NAMES[$i]} (pid $pid) ignored SIGTERM; killing it"
            kill -KILL "$pid" 2>/dev/null || true
        fi
        wait "$pid" 2>/dev/null || true
    done
    if [ "$status" -eq 0 ] || [ -z "${KEEP_SLURM_STATE:-}" ]; then
        rm -rf "$STATE"
    else
        say "daemon logs kept in $STATE"
    fi
    exit "$status"
}
trap stop_daemons EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

start() { # NAME CMD ...: run a daemon in the foreground, in the background of this script
    local name=$1
    shift
    "$@" >"$STATE/$name.out" 2>&1 &
    PIDS+=("$!")
    NAMES+=("$name")
}

wait_for() { # WHAT SECONDS CMD ...: poll CMD until it succeeds
    local what=$1 seconds=$2
    shift 2
    local deadline=$((SECONDS + seconds))
    while [ "$SECONDS" -lt "$deadline" ]; do
        "$@" >/dev/null 2>&1 && return 0
        for i in "${!PIDS[@]}"; do
            kill -0 "${PIDS[$i]}" 2>/dev/null ||
                die "${NAMES[$i]} exited while waiting for $what: $(tail -3 "$STATE/${NAMES[$i]}.out" | tr '\n' ' ')"
        done
        sleep 0.25
    done
    die "timed out after ${seconds}s waiting for $what (logs in $STATE)"
}

read -r DB_PORT DBD_PORT CTLD_PORT SLURMD_PORT < <(python3 - <<'EOF'
import socket
socks = [socket.socket() for _ in range(4)]
for s in socks:
    s.bind(("127.0.0.1", 0))
print(*(s.getsockname()[1] for s in socks))
EOF
)

HOST=$(hostname -s)
# "NodeName=vm CPUs=2 Boards=1 SocketsPerBoard=1 CoresPerSocket=2 ThreadsPerCore=1 RealMemory=24105"
NODE_HW=$(slurmd -C | head -1 | sed -e 's/^NodeName=[^ ]* //' -e 's/ *$//')
CPUS=$(sed -n 's/.*\bCPUs=\([0-9]*\).*/\1/p' <<<"$NODE_HW")
MEM=$(sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' <<<"$NODE_HW")
[ -n "$CPUS" ] && [ -n "$MEM" ] || die "cannot read CPUs and memory from slurmd -C: $NODE_HW"

mkdir -p "$STATE/ctld" "$STATE/spool" "$STATE/db"
head -c 1024 /dev/urandom >"$STATE/munge.key"
chmod 400 "$STATE/munge.key"
MUNGE_SOCKET="$STATE/munge.socket"

cat >"$STATE/slurm.conf" <<EOF
# One-node cluster for corridor-rl's tests, written by scripts/slurm_cluster.sh.
ClusterName=corridor
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCKET
CredType=cred/munge
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/spool
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/slurmctld.log
SlurmdLogFile=$STATE/slurmd.log
ProctrackType=proctrack/pgid
TaskPlugin=task/none
MpiDefault=none
SwitchType=switch/none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=$((MEM / CPUS))
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
AccountingStoragePort=$DBD_PORT
AccountingStoragePass=$MUNGE_SOCKET
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
KillWait=5
InactiveLimit=0
MinJobAge=300
NodeName=$HOST NodeAddr=127.0.0.1 $NODE_HW State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF

DB_PASS=$(head -c 12 /dev/urandom | od -An -tx1 | tr -d ' \n')
cat >"$STATE/slurmdbd.conf" <<EOF
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCKET
DbdHost=localhost
DbdPort=$DBD_PORT
SlurmUser=root
LogFile=$STATE/slurmdbd.log
PidFile=$STATE/slurmdbd.pid
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=$DB_PORT
StorageUser=slurm
StoragePass=$DB_PASS
StorageLoc=slurm_acct_db
EOF
chmod 600 "$STATE/slurmdbd.conf"
export SLURM_CONF="$STATE/slurm.conf" # every slurm command (and slurmdbd, for its conf) reads it

# --- start the daemons, each once the one it needs answers -----------------------------------
start munged munged --foreground --force --key-file="$STATE/munge.key" --socket="$MUNGE_SOCKET" \
    --pid-file="$STATE/munged.pid" --log-file="$STATE/munged.log" --seed-file="$STATE/munged.seed"
wait_for munged 20 munge --socket="$MUNGE_SOCKET" -n

mariadb-install-db --no-defaults --user=root --datadir="$STATE/db" --skip-test-db \
    --auth-root-authentication-method=socket >"$STATE/mariadb-install.out" 2>&1 ||
    die "mariadb-install-db failed: $(tail -3 "$STATE/mariadb-install.out" | tr '\n' ' ')"
DB_SOCKET="$STATE/mariadb.socket"
start mariadbd mariadbd --no-defaults --user=root --datadir="$STATE/db" --socket="$DB_SOCKET" \
    --port="$DB_PORT" --bind-address=127.0.0.1 --pid-file="$STATE/mariadbd.pid" \
    --innodb-buffer-pool-size=64M --log-error="$STATE/mariadbd.log"
wait_for mariadbd 60 mariadb --no-defaults --socket="$DB_SOCKET" -u root -e "SELECT 1"
mariadb --no-defaults --socket="$DB_SOCKET" -u root -e "
    CREATE DATABASE slurm_acct_db;
    CREATE USER 'slurm'@'127.0.0.1' IDENTIFIED BY '$DB_PASS';
    GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1';"

start slurmdbd slurmdbd -D
wait_for slurmdbd 60 sacctmgr -n list cluster
sacctmgr -i add cluster corridor >/dev/null

start slurmctld slurmctld -D -i -f "$SLURM_CONF"
start slurmd slurmd -D -N "$HOST" -f "$SLURM_CONF"
node_idle() { [ "$(sinfo -h -N -o %t 2>/dev/null)" = idle ]; }
wait_for "node $HOST idle in sinfo" 60 node_idle
say "cluster up: node $HOST, $NODE_HW (state in $STATE)"

# --- the command ------------------------------------------------------------------------------
# In the background, so that a signal to this script reaches its trap at once, and in a process
# group of its own (job control on), so that the trap can stop all of it and that it keeps the
# default SIGINT handling a plain background command would lose.
set -m
"$@" &
CMD_PID=$!
set +m
status=0
wait "$CMD_PID" || status=$?
CMD_PID=""
exit "$status"
