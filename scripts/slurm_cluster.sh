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
# `slurmd -C`), free ports, a throwaway database. The daemons (munged, mariadbd, slurmdbd,
# slurmctld, slurmd) run in the foreground as children of this script, and slurmd starts one
# slurmstepd per job step, which runs the job's processes (the batch script, srun, the submitit
# workers). On exit, whatever the command's status or a signal (INT, TERM, HUP), every one of
# them is ended: the jobs left are cancelled, the script waits for their steps to end, stops
# the daemons, then kills whatever of the cluster is still alive and says so in one line
# ("slurm_cluster: down; ..."). The command's exit status is passed on.
# Needs root and, where something is missing, apt-get; otherwise one line and exit 1. Bad usage
# (no command, or one that does not exist): one line and exit 2.
#
# How it knows what the cluster started: this script makes itself a child subreaper
# (prctl(PR_SET_CHILD_SUBREAPER), Linux 3.4+) before it starts anything. The kernel then
# reparents every orphan below it to it instead of to init: slurmstepd (which slurmd detaches by
# forking twice), a job's script and srun after slurmstepd is gone, a process a job put in a
# session of its own with setsid. So every process the cluster started stays, whatever it did,
# a descendant of this script, and the descendants of this script are only processes it started
# (the daemons, the command and what they started): ending "every live descendant" after the
# command and the daemons have been waited for ends exactly the cluster's leftovers and can
# never reach another user's or another session's processes (another cluster of this script
# has its own reaper). Process groups or sessions would not do (a job may leave its group,
# slurmstepd has its own), nor /proc environ markers (a job can be submitted with
# --export=NONE), nor cgroups (often read-only in containers, and systemd owns them elsewhere).
# Only a SIGKILL of this script itself escapes it: its orphans then go to init.
set -euo pipefail

say() { echo "slurm_cluster: $*" >&2; }
die() {
    say "$*"
    exit 1
}

USAGE="usage: scripts/slurm_cluster.sh CMD [ARGS ...] (runs CMD on a one-node SLURM cluster)"
usage_error() {
    say "$*"
    exit 2
}
[ $# -gt 0 ] || usage_error "$USAGE"
case $1 in
-h | --help)
    echo "$USAGE"
    exit 0
    ;;
-*) usage_error "unknown option $1; $USAGE" ;;
esac
command -v "$1" >/dev/null || usage_error "cannot run: no command $1; $USAGE"
[ "$(id -u)" -eq 0 ] || die "cannot run: needs root to install and start the SLURM daemons (run as root, e.g. in CI)"

# --- this script as the reaper of everything it starts (see the top) --------------------------
# python3 sets the flag, which execve keeps, and execs this script again, in the same process.
if [ "${SLURM_CLUSTER_REAPER:-}" != "$$" ]; then
    export SLURM_CLUSTER_REAPER=$$ # a nested run (another pid) sets up its own
    exec python3 -c '
import ctypes, os, sys
if ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0) != 0:  # PR_SET_CHILD_SUBREAPER
    err = os.strerror(ctypes.get_errno())
    sys.exit(f"slurm_cluster: cannot run: prctl(PR_SET_CHILD_SUBREAPER) failed: {err}")
os.execv(sys.argv[1], sys.argv[1:])
' "$BASH" "$0" "$@"
fi
unset SLURM_CLUSTER_REAPER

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

# Sets LEFT to the pids of the live processes below this script (the reaper, see the top) and
# LEFT_WHAT to "comm[pid]" of each. Pure bash (no command substitution, no pipe), so that the
# scan never sees a process of its own.
LEFT=()
LEFT_WHAT=()
scan_descendants() {
    local -A children=() comm_of=()
    local f line pid comm rest state ppid queue child
    LEFT=()
    LEFT_WHAT=()
    for f in /proc/[0-9]*/stat; do
        { read -r line <"$f"; } 2>/dev/null || continue # gone meanwhile
        pid=${line%% *}
        comm=${line#*\(}
        comm=${comm%\)*}
        rest=${line##*\) }
        read -r state ppid _ <<<"$rest"
        [ "$state" = Z ] && continue # exited, its parent not yet told; nothing left to end
        children[$ppid]+=" $pid"
        comm_of[$pid]=$comm
    done
    queue=("$$")
    while [ ${#queue[@]} -gt 0 ]; do
        for child in ${children[${queue[0]}]:-}; do
            LEFT+=("$child")
            LEFT_WHAT+=("${comm_of[$child]}[$child]")
            queue+=("$child")
        done
        queue=("${queue[@]:1}")
    done
}

steps_left() { # are slurmstepd processes of this cluster still running?
    local what
    scan_descendants
    for what in "${LEFT_WHAT[@]}"; do
        [[ $what == "slurmstepd["* ]] && return 0
    done
    return 1
}

stop_cluster() {
    local status=$? i pid
    trap - EXIT
    trap '' INT TERM HUP # the teardown is bounded (about a minute at worst); let it finish
    if [ -n "$CMD_PID" ] && kill -0 "$CMD_PID" 2>/dev/null; then
        # Interrupted: the command and every process it started stop first.
        kill -TERM -- "-$CMD_PID" 2>/dev/null || true
        for _ in $(seq 100); do
            kill -0 "$CMD_PID" 2>/dev/null || break
            sleep 0.1
        done
        kill -KILL -- "-$CMD_PID" 2>/dev/null || true
        wait "$CMD_PID" 2>/dev/null || true
    fi
    if [[ " ${NAMES[*]} " == *" slurmctld "* ]]; then
        # Cancel the jobs and wait until squeue has none. Then wait until their steps have
        # ended too: squeue can be empty while a cancelled step's slurmstepd is still tearing
        # down, and one that loses slurmd and slurmctld then never ends (seen alive 45 minutes
        # later, with its job script and srun, ignoring SIGTERM). A step cancelled gets SIGTERM,
        # then SIGKILL KillWait (5 s) later, so 20 s is ample; what still runs then is killed
        # below, after the daemons.
        timeout 10 scancel --user=root >/dev/null 2>&1 || true
        for _ in $(seq 40); do
            [ -z "$(timeout 5 squeue -h -o %A 2>/dev/null)" ] && break
            sleep 0.5
        done
        for _ in $(seq 40); do
            steps_left || break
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
    # The check: the command and the daemons have been waited for, so any process still below
    # this script is one the cluster (or the command) left behind. SIGKILL, since slurmstepd
    # ignores SIGTERM; in rounds, for what a process forks before it is killed. (A pid scanned
    # and then freed before the kill is not handed to another process that soon: Linux hands
    # out pids in increasing order up to pid_max before it reuses one.)
    local -A killed=()
    for _ in $(seq 50); do
        scan_descendants
        [ ${#LEFT[@]} -gt 0 ] || break
        for i in "${!LEFT[@]}"; do
            killed[${LEFT[$i]}]=${LEFT_WHAT[$i]}
        done
        kill -KILL "${LEFT[@]}" 2>/dev/null || true
        sleep 0.1 # bash reaps the orphans it adopted as they end
    done
    scan_descendants
    if [ ${#LEFT[@]} -gt 0 ]; then
        say "down, but ${#LEFT[@]} of its processes outlived SIGKILL: ${LEFT_WHAT[*]}"
        [ "$status" -ne 0 ] || status=1
    elif [ ${#killed[@]} -gt 0 ]; then
        local n="${#killed[@]} processes"
        [ ${#killed[@]} -gt 1 ] || n="1 process"
        say "down; killed $n of the cluster still running after its daemons stopped: ${killed[*]}"
    else
        say "down; no process of the cluster left"
    fi
    if [ "$status" -eq 0 ] || [ -z "${KEEP_SLURM_STATE:-}" ]; then
        rm -rf "$STATE"
    else
        say "daemon logs kept in $STATE"
    fi
    exit "$status"
}
trap stop_cluster EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
trap 'exit 129' HUP

start() { # NAME CMD ...: run a daemon in the foreground, in the background of this script
    local name=$1
    shift
    # In a process group of its own (job control on while it starts): a Ctrl-C reaches the
    # terminal's whole foreground group, and the SLURM daemons shut down on SIGINT, so in this
    # script's group they would go at once, before the jobs are cancelled, leaving their steps
    # retrying for ever to report to slurmctld. Out of it, they stop when the teardown says.
    set -m
    "$@" >"$STATE/$name.out" 2>&1 &
    set +m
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
