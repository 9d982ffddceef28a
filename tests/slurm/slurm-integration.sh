#!/usr/bin/env bash
# `gouache farm slurm` against a real Slurm: munged, slurmctld and slurmd started here on
# localhost with a minimal slurm.conf (no cgroup plugins, no accounting), private ports, sockets
# and state in a temporary folder. A 10-frame job in chunks of 4 is submitted with one injected
# failure: frame 6's input file is missing, so array task 1 (frames 5-8) fails with gouache's exit
# code 4. slurmctld must record the memory (MinMemoryNode), CPUs and extra #SBATCH line the
# script asked for (`scontrol show job`). The input is then restored, only task 1 is resubmitted (sbatch --array=1), and every
# frame must exist, open as an image, and equal a local render of the same frames.
#
#   tests/slurm/slurm-integration.sh GOUACHE_BINARY [WORK_DIR]
#
# Exit: 0 passed, 1 failed, 77 skipped (CTest SKIP_RETURN_CODE): Slurm or munge cannot be
# installed or their daemons cannot start on this machine, which says nothing about gouache
# (scripts/setup.sh --tests installs them; with CI=true a skip fails instead).
# Only the daemons this script started are stopped, by their PIDs.
set -uo pipefail

SKIP=77
GOUACHE=$(readlink -f "${1:?usage: slurm-integration.sh GOUACHE_BINARY [WORK_DIR]}")
if [[ -n ${2:-} ]]; then
    WORK=$(readlink -f "$2")
    rm -rf "$WORK"   # a previous run's frames would be skipped by --skip-existing
    mkdir -p "$WORK"
else
    WORK=$(mktemp -d /tmp/gouache-slurm.XXXXXX)
fi
TIMEOUT=${GOUACHE_SLURM_TIMEOUT:-120}   # seconds, for each wait

say() { echo "slurm-integration: $*"; }
# Under CI (CI=true) a skip is a failure: CI must not be green without this test having run.
skip() {
    if [[ ${CI:-} == true ]]; then say "FAILED (CI=true, where a skip is a failure): $*"; exit 1; fi
    say "SKIPPED: $*"; exit $SKIP
}
fail() { say "FAILED: $*"; dump_logs; exit 1; }
dump_logs() {
    for f in "$WORK"/log/*.log "$WORK"/jobs/*.out; do
        [[ -f $f ]] || continue
        echo "---- $f (last 15 lines)"; tail -n 15 "$f"
    done
}

[[ -x $GOUACHE ]] || { say "FAILED: $GOUACHE is not an executable"; exit 1; }
for tool in iinfo idiff; do command -v $tool >/dev/null || { say "FAILED: $tool (openimageio-tools) missing"; exit 1; }; done

# 1. The packages (Debian's; the first run installs them).
need=()
for p in slurmctld:slurmctld slurmd:slurmd sbatch:slurm-client munged:munge; do
    command -v "${p%%:*}" >/dev/null 2>&1 || [[ -x /usr/sbin/${p%%:*} ]] || need+=("${p#*:}")
done
if ((${#need[@]})); then
    command -v apt-get >/dev/null || skip "Slurm is not installed (${need[*]}) and there is no apt-get to install it"
    [[ $(id -u) == 0 ]] || skip "Slurm is not installed (${need[*]}) and installing needs root"
    say "installing ${need[*]} (Debian packages)"
    apt_install() { DEBIAN_FRONTEND=noninteractive timeout 600 apt-get install -y --no-install-recommends "${need[@]}"; }
    # A fresh image may have no package lists yet: update once, then try again.
    if ! apt_install >"$WORK.apt.log" 2>&1 && ! { timeout 300 apt-get update && apt_install; } >>"$WORK.apt.log" 2>&1; then
        tail -n 5 "$WORK.apt.log"
        skip "apt-get install ${need[*]} failed (no network or no package source?)"
    fi
fi
export PATH=$PATH:/usr/sbin:/sbin
[[ $(id -u) == 0 ]] || skip "slurmd must run as root to start jobs (running as uid $(id -u))"

mkdir -p "$WORK"/{etc,log,run,state,spool,jobs,out,local,in}
# munged's key and socket: a short private folder (a Unix socket path has at most 107 bytes).
MUNGE_DIR=$(mktemp -d /tmp/gouache-munge.XXXXXX)
chmod 700 "$MUNGE_DIR"
PIDS=()
cleanup() {
    local pid
    for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null; done
    for pid in "${PIDS[@]}"; do
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$pid" 2>/dev/null
    done
    rm -rf "$MUNGE_DIR"
}
trap cleanup EXIT

wait_for() {  # wait_for SECONDS DESCRIPTION COMMAND...
    local t=$1 what=$2; shift 2
    local end=$((SECONDS + t))
    until "$@" >/dev/null 2>&1; do
        ((SECONDS < end)) || return 1
        sleep 0.5
    done
}

# 2. munged with its own key, socket, pid and log (foreground, so $! is the daemon).
MUNGE_SOCKET=$MUNGE_DIR/munge.socket
dd if=/dev/urandom of="$MUNGE_DIR/munge.key" bs=1024 count=1 status=none
chmod 400 "$MUNGE_DIR/munge.key"
munged -F --force --socket="$MUNGE_SOCKET" --key-file="$MUNGE_DIR/munge.key" --pid-file="$MUNGE_DIR/munged.pid" \
    --log-file="$WORK/log/munged.log" --seed-file="$MUNGE_DIR/seed" >"$WORK/log/munged.stdout.log" 2>&1 &
PIDS+=($!)
wait_for 15 munge bash -c "munge -S '$MUNGE_SOCKET' -n | unmunge -S '$MUNGE_SOCKET'" ||
    { cat "$WORK/log/munged.stdout.log" "$WORK/log/munged.log" 2>/dev/null | tail -n 5; skip "munged did not start"; }
say "munged running (pid ${PIDS[0]})"

# 3. slurm.conf: one node (this host), one partition, no cgroups, no accounting, private ports.
HOST=$(hostname -s 2>/dev/null || cat /proc/sys/kernel/hostname)
CPUS=$(nproc)
MEM_MIB=$(( $(awk '/^MemTotal:/ {print $2}' /proc/meminfo) / 1024 - 256 ))  # what jobs' --mem may ask for
PORT=$((20000 + RANDOM % 20000))
export SLURM_CONF=$WORK/etc/slurm.conf
cat >"$SLURM_CONF" <<CONF
ClusterName=gouachetest
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$MUNGE_SOCKET
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
ReturnToService=2
SlurmdParameters=config_overrides
MinJobAge=600
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/run/slurmctld.pid
SlurmdPidFile=$WORK/run/slurmd.pid
SlurmctldLogFile=$WORK/log/slurmctld.log
SlurmdLogFile=$WORK/log/slurmd.log
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM_MIB State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF

slurmctld -D -i -f "$SLURM_CONF" >"$WORK/log/slurmctld.stdout.log" 2>&1 &
PIDS+=($!)
wait_for 30 slurmctld scontrol ping ||
    { tail -n 8 "$WORK/log/slurmctld.stdout.log" "$WORK/log/slurmctld.log" 2>/dev/null; skip "slurmctld did not start"; }
slurmd -D -f "$SLURM_CONF" -N "$HOST" >"$WORK/log/slurmd.stdout.log" 2>&1 &
PIDS+=($!)
node_idle() { [[ $(sinfo -h -n "$HOST" -o %t 2>/dev/null) == idle* ]]; }
wait_for 60 slurmd node_idle ||
    { tail -n 8 "$WORK/log/slurmd.stdout.log" "$WORK/log/slurmd.log" 2>/dev/null; sinfo 2>&1 | tail -n 3; skip "slurmd did not register the node idle"; }
say "slurmctld (pid ${PIDS[1]}) and slurmd (pid ${PIDS[2]}) up, node $HOST idle, port $PORT"

# 4. The job: read in.####.exr → blur → out.####.exr over frames 1-10; frame 6's input missing.
cat >"$WORK/make-inputs.json" <<'JSON'
{"format": "gouache-graph", "version": 1, "settings": {"width": 32, "height": 24},
 "nodes": {"n": {"type": "noise", "params": {"z": {"expr": "frame * 0.3"}}},
           "w": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "in/in.####.exr"}}},
 "outputs": ["w"]}
JSON
cat >"$WORK/job.json" <<'JSON'
{"format": "gouache-graph", "version": 1, "settings": {"width": 32, "height": 24},
 "nodes": {"r": {"type": "read", "params": {"path": "in/in.####.exr"}},
           "b": {"type": "blur", "inputs": {"in": "r"}, "params": {"sigma": 1.5}},
           "w": {"type": "write", "inputs": {"in": "b"}, "params": {"path": "out/out.####.exr"}}},
 "outputs": ["w"]}
JSON
"$GOUACHE" render "$WORK/make-inputs.json" --frames 1-10 -q || fail "rendering the input frames"
"$GOUACHE" render "$WORK/job.json" --frames 1-10 -o "$WORK/local/local.####.exr" -q || fail "the local render"
mv "$WORK/in/in.0006.exr" "$WORK/in6.exr"   # the injected failure: task 1 (frames 5-8) cannot read frame 6

cd "$WORK/jobs"
submit_out=$("$GOUACHE" farm slurm "$WORK/job.json" --frames 1-10 --chunk 4 --job-name gouache_it \
    --cpus-per-task 1 --sbatch=--comment=gouache-it --output-dir "$WORK/jobs" --script "$WORK/jobs/job.sbatch" --submit) || fail "gouache farm slurm --submit: $submit_out"
echo "$submit_out"
JOB=$(sed -n 's/^submitted job \([0-9][0-9]*\).*/\1/p' <<<"$submit_out")
[[ -n $JOB ]] || fail "no job id in: $submit_out"

job_done() { [[ -z $(squeue -h -j "$1" 2>/dev/null) ]]; }
task_field() {  # task_field JOB TASK FIELD → the value in `scontrol show job` of that array task
    scontrol show job -o "$1" 2>/dev/null | grep -E "(^| )ArrayTaskId=$2( |$)" | grep -o "$3=[^ ]*" | head -n 1 | cut -d= -f2
}
wait_for "$TIMEOUT" "job $JOB" job_done "$JOB" || { squeue; fail "job $JOB did not finish in ${TIMEOUT}s"; }
# What the script asked for is what slurmctld recorded for the job.
MEM=$(sed -n 's/^#SBATCH --mem=\([0-9][0-9]*M\)$/\1/p' "$WORK/jobs/job.sbatch")
[[ -n $MEM ]] || fail "no #SBATCH --mem line in the script"
to_mib() {  # 192M → 192, 2G → 2048 (scontrol prints whole GiB as G)
    local v=${1%[MGT]} u=${1: -1}
    case $u in M) echo "$v" ;; G) echo $((v * 1024)) ;; T) echo $((v * 1024 * 1024)) ;; *) echo "$1" ;; esac
}
[[ $(to_mib "$(task_field "$JOB" 0 MinMemoryNode)") == "$(to_mib "$MEM")" ]] ||
    fail "slurmctld records MinMemoryNode=$(task_field "$JOB" 0 MinMemoryNode), the script asked for --mem=$MEM"
[[ $(task_field "$JOB" 0 NumCPUs) == 1 && $(task_field "$JOB" 0 Comment) == gouache-it ]] ||
    fail "the job's CPUs ($(task_field "$JOB" 0 NumCPUs)) or comment ($(task_field "$JOB" 0 Comment)) are not the script's"
say "job $JOB: slurmctld records --mem=$MEM as MinMemoryNode, 1 CPU per task, the extra #SBATCH line"
for t in 0 1 2; do say "job $JOB task $t: $(task_field "$JOB" $t JobState) exit $(task_field "$JOB" $t ExitCode)"; done
[[ $(task_field "$JOB" 0 JobState) == COMPLETED && $(task_field "$JOB" 2 JobState) == COMPLETED ]] ||
    fail "tasks 0 and 2 should have completed"
[[ $(task_field "$JOB" 1 JobState) == FAILED && $(task_field "$JOB" 1 ExitCode) == 4:0 ]] ||
    fail "task 1 should have failed with gouache's exit code 4 (missing input)"
grep -q '"frame":6,.*"status":"rendered"' "$WORK"/jobs/gouache_it_"$JOB"_1.out && fail "frame 6 reported as rendered without its input"
for f in 6 7 8; do [[ -e $WORK/out/out.000$f.exr ]] && fail "frame $f exists after the failed task"; done

# 5. Restore the input and retry only the failed index.
mv "$WORK/in6.exr" "$WORK/in/in.0006.exr"
JOB2=$(sbatch --parsable --array=1 "$WORK/jobs/job.sbatch") || fail "resubmitting task 1"
JOB2=${JOB2%%;*}
wait_for "$TIMEOUT" "job $JOB2" job_done "$JOB2" || { squeue; fail "job $JOB2 did not finish in ${TIMEOUT}s"; }
say "retry job $JOB2 task 1: $(task_field "$JOB2" 1 JobState) exit $(task_field "$JOB2" 1 ExitCode)"
[[ $(task_field "$JOB2" 1 JobState) == COMPLETED ]] || fail "the retried task 1 did not complete"
# The retry skipped frame 5 (written before the failure) and rendered 6-8.
grep -q '"frame":5,.*"status":"skipped"' "$WORK"/jobs/gouache_it_"$JOB2"_1.out || fail "the retry did not skip frame 5"

# 6. Every frame: exists, opens as an image, equals the local render.
for f in $(seq 1 10); do
    n=$(printf %04d "$f")
    out=$WORK/out/out.$n.exr
    [[ -f $out ]] || fail "frame $f missing: $out"
    iinfo "$out" | grep -Eq '32 x +24' || fail "frame $f is not a 32x24 image: $(iinfo "$out" 2>&1)"
    idiff -q "$WORK/local/local.$n.exr" "$out" >/dev/null || fail "frame $f differs from the local render"
done
say "PASSED: job $JOB (3 tasks, task 1 failed with exit 4 as injected) + retry $JOB2 of task 1; 10 frames equal the local render"
