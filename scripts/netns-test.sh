#!/usr/bin/env bash
# Two hosts on one machine: the learner (1 local actor) in one network namespace, an actor host
# (navrl-bridge actors, 2 actors) in another, joined by a veth pair and Zenoh over TCP on the
# namespaces' own 10.x addresses. Checks from the run folders that remote actors' trajectories
# reached the learner through the bridge and that they acted with advancing weights (so weights
# crossed too), and that nothing is left in shared memory. The namespaces are always removed.
# Where namespaces are not allowed (not root, a container without CAP_SYS_ADMIN), it says so and
# runs both sides on 127.0.0.1.
#
#   scripts/netns-test.sh [--disconnect | --flap] [--episodes N] [--keep DIR]
#     --disconnect  kill the actor host mid-run (SIGKILL), check the learner goes on, start it
#                   again and check that trajectories resume
#     --flap        take the veth link down for 12 s (longer than Zenoh's 10 s lease, so both
#                   sides see the host leave), check the learner goes on, bring it back and check
#                   that the same actor host reconnects and its trajectories resume (namespaces only)
#     --keep DIR    leave the run folders in DIR (tests/remote.rs reads them)
# Uses the release binaries (cargo build --release --bins); NAVRL_BIN_DIR overrides.
# NAVRL_NETNS_TEST_LOOPBACK=1 forces the loopback fallback.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin=${NAVRL_BIN_DIR:-$root/target/release}
disconnect=0 flap=0 episodes="" keep=""
while (($#)); do
  case "$1" in
    --disconnect) disconnect=1; shift ;;
    --flap) flap=1; shift ;;
    --episodes) episodes=${2:?--episodes needs a number}; shift 2 ;;
    --keep) keep=${2:?--keep needs a folder}; shift 2 ;;
    *) echo "netns-test: unknown flag '$1' (flags: --disconnect, --flap, --episodes N, --keep DIR)" >&2; exit 2 ;;
  esac
done
[[ -n "$episodes" ]] || episodes=$((flap ? 2000 : disconnect ? 1500 : 500))
for b in learner actor navrl-bridge; do
  [[ -x "$bin/$b" ]] || { echo "netns-test: $bin/$b missing; build with: cargo build --release --bins" >&2; exit 2; }
done

tag=$$
run_id="nt$tag-$(date +%N | cut -c1-6)"
ns_l="navrl-l$tag" ns_a="navrl-a$tag" veth_l="nvl$tag" veth_a="nva$tag"
work=${keep:-$(mktemp -d)}
mkdir -p "$work"
pids=() netns=0

cleanup() {
  local rc=$?
  for p in ${pids[@]+"${pids[@]}"}; do kill -TERM "$p" 2>/dev/null || true; done
  sleep 0.5
  for p in ${pids[@]+"${pids[@]}"}; do kill -KILL "$p" 2>/dev/null || true; done
  if ((netns)); then
    ip netns del "$ns_l" 2>/dev/null || true
    ip netns del "$ns_a" 2>/dev/null || true
  fi
  [[ -n "$keep" ]] || rm -rf "$work"
  exit $rc
}
trap cleanup EXIT INT TERM

# NAVRL_NETNS_TEST_LOOPBACK=1 forces the loopback fallback (to test it where namespaces work).
if [[ -z "${NAVRL_NETNS_TEST_LOOPBACK:-}" ]] && ip netns add "$ns_l" 2>/dev/null; then
  netns=1
  ip netns add "$ns_a"
  ip link add "$veth_l" type veth peer name "$veth_a"
  ip link set "$veth_l" netns "$ns_l"
  ip link set "$veth_a" netns "$ns_a"
  ip -n "$ns_l" addr add 10.231.0.1/24 dev "$veth_l"
  ip -n "$ns_a" addr add 10.231.0.2/24 dev "$veth_a"
  for n in "$ns_l" "$ns_a"; do ip -n "$n" link set lo up; done
  ip -n "$ns_l" link set "$veth_l" up
  ip -n "$ns_a" link set "$veth_a" up
  in_l=(ip netns exec "$ns_l") in_a=(ip netns exec "$ns_a")
  addr=10.231.0.1 port=7447
  echo "netns-test: learner in namespace $ns_l ($addr), actor host in $ns_a (10.231.0.2)"
else
  echo "netns-test: network namespaces are not allowed here (ip netns add failed); falling back to 127.0.0.1 loopback" && [[ -z "${NAVRL_NETNS_TEST_LOOPBACK:-}" ]] || echo "netns-test: (forced by NAVRL_NETNS_TEST_LOOPBACK)"
  in_l=() in_a=()
  addr=127.0.0.1 port=$((20000 + tag % 20000))
fi
endpoint="tcp/$addr:$port"

start_actor_host() {
  # Own domain (tag nt): never the learner's shared memory, even on one machine.
  "${in_a[@]}" "$bin/navrl-bridge" actors --connect "$endpoint" --actors 2 --host-tag nt \
    --out "$work/actors" --set remote.connect_timeout_s=60 >>"$work/actors.log" 2>&1 &
  actor_host=$!
  pids+=("$actor_host")
}
# The actor host first: it waits for the run, so it joins within a second of the learner's start.
start_actor_host

"${in_l[@]}" "$bin/learner" train --quiet --actors 1 --run-id "$run_id" --out "$work/learner" \
  --config "$root/tests/fixtures/configs/tiny.toml" --map "$root/shared/maps/example/map.toml" \
  --set "protocol.train_episodes=$episodes" --set "remote.listen=[\"$endpoint\"]" >"$work/learner.log" 2>&1 &
learner=$!
pids+=("$learner")

# Counters of the learner-side bridge, written every second.
json() {  # json FILE EXPR: evaluates a Python expression over the file's object `j`
  python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); r=eval(sys.argv[2]); print(int(r) if isinstance(r,bool) else r)' "$1" "$2"
}
crossed() { json "$work/learner/bridge.json" 'j["trajectories"]' 2>/dev/null || echo 0; }
wait_crossed() {  # wait until more than $1 trajectories crossed, or the learner ends
  local t=0
  while (($(crossed) <= $1)); do
    kill -0 "$learner" 2>/dev/null || return 1
    sleep 0.2; t=$((t + 1))
    ((t < 600)) || return 1
  done
}

if ((disconnect)); then
  wait_crossed 5 || { echo "netns-test: FAIL: no trajectory crossed before the disconnect" >&2; tail -20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
  kill -KILL "$actor_host"
  wait "$actor_host" 2>/dev/null || true
  before=$(crossed)
  echo "netns-test: actor host killed after $before trajectories crossed"
  sleep 3
  kill -0 "$learner" 2>/dev/null || { echo "netns-test: FAIL: the learner stopped when the actor host went away" >&2; exit 1; }
  echo "$before" >"$work/before-reconnect"
  start_actor_host
  wait_crossed $((before + 5)) || { echo "netns-test: FAIL: trajectories did not resume after the actor host came back" >&2; tail -20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
  echo "netns-test: trajectories resumed ($(crossed) crossed)"
fi

if ((flap)); then
  if ((netns)); then
    wait_crossed 5 || { echo "netns-test: FAIL: no trajectory crossed before the link went down" >&2; tail -20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
    ip -n "$ns_a" link set "$veth_a" down
    echo "netns-test: link down after $(crossed) trajectories crossed"
    sleep 12
    kill -0 "$learner" 2>/dev/null || { echo "netns-test: FAIL: the learner stopped while the link was down" >&2; exit 1; }
    before=$(crossed)
    echo "$before" >"$work/before-reconnect"
    ip -n "$ns_a" link set "$veth_a" up
    wait_crossed $((before + 5)) || { echo "netns-test: FAIL: trajectories did not resume after the link came back" >&2; tail -20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
    echo "netns-test: trajectories resumed after the link came back ($(crossed) crossed)"
  else
    echo "netns-test: --flap needs network namespaces; skipped the link flap"
  fi
fi

status=0
wait "$learner" || status=$?
if ((status != 0)); then
  echo "netns-test: FAIL: the learner exited with $status" >&2; tail -30 "$work/learner.log" >&2; exit 1
fi
# The learner's bridge sends "end" on the way out: the actor host stops by itself.
for _ in $(seq 100); do kill -0 "$actor_host" 2>/dev/null || break; sleep 0.1; done
if kill -0 "$actor_host" 2>/dev/null; then
  echo "netns-test: FAIL: the actor host did not stop at the end of the run" >&2; exit 1
fi
wait "$actor_host" || { echo "netns-test: FAIL: the actor host exited with an error" >&2; tail -20 "$work/actors.log" >&2; exit 1; }

s="$work/learner/summary.json" b="$work/learner/bridge.json"
fail=0
check() { if [[ "$(json "$2" "$3" 2>/dev/null)" == 1 ]]; then echo "netns-test: ok: $1"; else echo "netns-test: FAIL: $1" >&2; fail=1; fi; }
a='j["actors"]'
check "remote actors 100 and 101 delivered trajectories to the learner" "$s" "all($a[k]['trajectories'] > 3 for k in ('100', '101'))"
check "remote actors acted with advancing weights (weights crossed)" "$s" "all($a[k]['max_version'] > $a[k]['min_version'] for k in ('100', '101'))"
check "the learner's bridge carried them (its counters hold the remote ids only)" "$b" "sorted(j['by_actor']) == ['100', '101']"
check "the learner's local actor trained too" "$s" "$a['0']['trajectories'] > 0"
check "the actor host received weights over the link" "$work/actors/bridge.json" "j['weights'] > 1"
if ((disconnect)); then check "the actor host was seen joining twice" "$b" "j['hosts_joined'] >= 2"; fi
if ((flap && netns)); then check "the learner saw the host leave and rejoin" "$b" "j['hosts_left'] >= 1 and j['hosts_joined'] >= 2"; fi
residue=$(ls /dev/shm 2>/dev/null | grep -c "$run_id" || true)
if ((residue == 0)); then echo "netns-test: ok: no shared-memory residue"; else echo "netns-test: FAIL: $residue shared-memory files of the run left in /dev/shm" >&2; fail=1; fi
((fail == 0)) || exit 1
echo "netns-test: PASS ($([[ $netns == 1 ]] && echo "two network namespaces" || echo "loopback"), $(json "$b" 'j["trajectories"]') trajectories and $(json "$b" 'j["weights"]') weights crossed)"
