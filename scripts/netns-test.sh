#!/usr/bin/env bash
# Two hosts on one machine: the learner (1 local actor) in one network namespace, an actor host
# (navrl-bridge actors, 2 actors) in another, joined by a veth pair and Zenoh on the
# namespaces' own 10.x addresses, over mutual TLS with certificates made by `navrl-bridge certs`
# in the work folder (--password: user/password). Checks from the run folders that remote actors' trajectories
# reached the learner through the bridge and that they acted with advancing weights (so weights
# crossed too), and that nothing is left in shared memory. The namespaces are always removed.
# Where namespaces are not allowed (not root, a container without CAP_SYS_ADMIN), it says so and
# runs both sides on 127.0.0.1.
#
#   scripts/netns-test.sh [--disconnect | --flap | --intruders | --password | --hostile] [--episodes N] [--keep DIR]
#     --disconnect  kill the actor host mid-run (SIGKILL), check the learner goes on, start it
#                   again and check that trajectories resume
#     --flap        take the veth link down for 12 s (longer than Zenoh's 10 s lease, so both
#                   sides see the host leave), check the learner goes on, bring it back and check
#                   that the same actor host reconnects and its trajectories resume (namespaces only)
#     --intruders   two more hosts in the actor namespace: "rogue", with a certificate from another
#                   CA (refused by the TLS handshake), and "intruder", with a valid certificate,
#                   which tries to publish weights and the end, to pose as host nt and to send
#                   nt's actor ids (navrl-bridge actors --intrude): access control and the
#                   bridge's id check refuse it all
#     --password    user/password mode on tcp/ endpoints instead of TLS, and one more host with
#                   a wrong password (refused)
#     --hostile     one more host, with a valid certificate, whose one "actor" (id 200) sends
#                   three trajectories breaking each rule the learner checks, and one with an
#                   actor id outside its range: the learner refuses and counts each
#     --keep DIR    leave the run folders in DIR (tests/remote.rs reads them)
# Uses the release binaries (cargo build --release --bins); NAVRL_BIN_DIR overrides.
# NAVRL_NETNS_TEST_LOOPBACK=1 forces the loopback fallback.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin=${NAVRL_BIN_DIR:-$root/target/release}
disconnect=0 flap=0 intruders=0 password=0 hostile=0 episodes="" keep=""
while (($#)); do
  case "$1" in
    --disconnect) disconnect=1; shift ;;
    --flap) flap=1; shift ;;
    --intruders) intruders=1; shift ;;
    --password) password=1; shift ;;
    --hostile) hostile=1; shift ;;
    --episodes) episodes=${2:?--episodes needs a number}; shift 2 ;;
    --keep) keep=${2:?--keep needs a folder}; shift 2 ;;
    *) echo "netns-test: unknown flag '$1' (flags: --disconnect, --flap, --intruders, --password, --hostile, --episodes N, --keep DIR)" >&2; exit 2 ;;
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
certs="$work/certs"
# Mutual TLS, the mode the docs recommend, except for --password. The scenarios that break links
# mid-traffic (a killed host, a link taken down) are where zenoh-link-tls 1.10.2's read/write
# race aborts a bridge; they exercise the workspace's patched copy (vendor/zenoh-link-tls).
auth=tls
if ((password)); then auth=password; fi
if [[ $auth == password ]]; then
  # User/password: the learner's host holds user:password lines, each actor host its own.
  endpoint="tcp/$addr:$port"
  (umask 077; printf 'nt:%s\nintruder:%s\n' "nt-$RANDOM$RANDOM" "i-$RANDOM$RANDOM" >"$work/users"; cut -d: -f2 <(head -1 "$work/users") >"$work/nt.pw"; cut -d: -f2 <(sed -n 2p "$work/users") >"$work/intruder.pw"; echo wrong >"$work/bad.pw")
  hostile_auth=(--set "remote.user=\"intruder\"" --set "remote.password_file=\"$work/intruder.pw\"")
  learner_auth=(--set "remote.password_file=\"$work/users\"")
  actor_auth=(--set "remote.user=\"nt\"" --set "remote.password_file=\"$work/nt.pw\"")
else
  endpoint="tls/$addr:$port"
  "$bin/navrl-bridge" certs --out "$certs" --learner-host "$addr" --actor-host nt --actor-host intruder >"$work/certs.log"
  learner_auth=(--config "$certs/learner-host.toml")
  actor_auth=(--config "$certs/actor-host-nt.toml")
  hostile_auth=(--config "$certs/actor-host-intruder.toml")
fi

start_actor_host() {
  # Own domain (tag nt, its certificate's common name or user name): never the learner's
  # shared memory, even on one machine.
  "${in_a[@]}" "$bin/navrl-bridge" actors --connect "$endpoint" --actors 2 "${actor_auth[@]}" \
    --out "$work/actors" --set remote.connect_timeout_s=60 >>"$work/actors.log" 2>&1 &
  actor_host=$!
  pids+=("$actor_host")
}
refused_hosts=()
start_refused_host() {  # start_refused_host NAME FLAGS...: a host the learner's host must not let in
  local name=$1; shift
  "${in_a[@]}" "$bin/navrl-bridge" actors --connect "$endpoint" --actors 1 --actor-id-offset 300 --out "$work/$name" \
    --set remote.connect_timeout_s=15 "$@" >"$work/$name.log" 2>&1 &
  pids+=("$!") refused_hosts+=("$name:$!")
}
# The actor host first: it waits for the run, so it joins within a second of the learner's start.
start_actor_host

"${in_l[@]}" "$bin/learner" train --quiet --actors 1 --run-id "$run_id" --out "$work/learner" \
  --config "$root/tests/fixtures/configs/tiny.toml" --map "$root/world/maps/example/map.toml" \
  "${learner_auth[@]}" --set "protocol.train_episodes=$episodes" --set "remote.listen=[\"$endpoint\"]" >"$work/learner.log" 2>&1 &
learner=$!
pids+=("$learner")

# Counters of the learner-side bridge, written every second.
json() {  # json FILE EXPR: evaluates a Python expression over the file's object `j`
  python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); r=eval(sys.argv[2]); print(int(r) if isinstance(r,bool) else r)' "$1" "$2"
}
bridge_count() {  # bridge_count EXPR: a count in the learner's bridge.json, 0 until the file holds it (it is rewritten while we read it)
  local n
  n=$(json "$work/learner/bridge.json" "$1" 2>/dev/null) || n=0
  [[ $n =~ ^[0-9]+$ ]] || n=0
  echo "$n"
}
crossed() { bridge_count 'j["trajectories"]'; }
wait_crossed() {  # wait until more than $1 trajectories crossed: 1 on a timeout, 2 when the learner ended first
  local t=0
  while (($(crossed) <= $1)); do
    kill -0 "$learner" 2>/dev/null || return 2
    sleep 0.2; t=$((t + 1))
    ((t < 600)) || return 1
  done
}
# The local actor trains on while the remote host is away; on a fast machine it can finish the
# run's episodes before the host is back, which shows nothing about the reconnect. Exit 3 then,
# naming the budget, so the caller can run it again with more episodes.
too_short() {
  echo "netns-test: too short: the learner finished its $episodes episodes before $1 (run again with more --episodes)" >&2
  exit 3
}

if ((password)); then
  start_refused_host wrong-password --set 'remote.user="nt"' --set "remote.password_file=\"$work/bad.pw\""
fi
if ((intruders)); then
  # Another CA's certificate for the tag nt; it trusts the run's CA, so only the learner host's
  # check of client certificates can refuse it.
  "$bin/navrl-bridge" certs --out "$work/rogue-certs" --actor-host nt >/dev/null
  start_refused_host rogue --config "$work/rogue-certs/actor-host-nt.toml" --set "remote.tls_ca=\"$certs/ca.pem\""
  # Once nt has joined (its ids announced), the intruder, with a valid certificate of its own.
  wait_crossed 5 || { echo "netns-test: FAIL: no trajectory crossed before the intruder" >&2; tail -n 20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
  "${in_a[@]}" "$bin/navrl-bridge" actors --connect "$endpoint" --config "$certs/actor-host-intruder.toml" --actors 1 \
    --actor-id-offset 200 --intrude nt/100 --out "$work/intruder" >"$work/intruder.log" 2>&1 &
  intruder=$!
  pids+=("$intruder")
  # Its 20 forgeries under its own key must all reach the learner's bridge before the run ends,
  # or the count checked below says only how far they got.
  refused_outside() { bridge_count "j['refused_by_host']['intruder']['outside_range']"; }
  t=0
  while (($(refused_outside) < 20)); do
    if ! kill -0 "$learner" 2>/dev/null; then
      (($(refused_outside) >= 20)) || too_short "all 20 of the intruder's forgeries reached it"
      break
    fi
    sleep 0.2; t=$((t + 1))
    ((t < 600)) || { echo "netns-test: FAIL: the intruder's forgeries did not all reach the learner within 120 s" >&2; tail -n 20 "$work/intruder.log" >&2; exit 1; }
  done
fi

if ((hostile)); then
  wait_crossed 5 || { echo "netns-test: FAIL: no trajectory crossed before the hostile host" >&2; tail -n 20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
  "${in_a[@]}" "$bin/navrl-bridge" actors --connect "$endpoint" "${hostile_auth[@]}" --actors 1 \
    --actor-id-offset 200 --hostile --out "$work/hostile" >"$work/hostile.log" 2>&1 &
  hostile_host=$!
  pids+=("$hostile_host")
fi

if ((disconnect)); then
  wait_crossed 5 || { echo "netns-test: FAIL: no trajectory crossed before the disconnect" >&2; tail -n 20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
  kill -KILL "$actor_host"
  wait "$actor_host" 2>/dev/null || true
  before=$(crossed)
  echo "netns-test: actor host killed after $before trajectories crossed"
  sleep 3
  kill -0 "$learner" 2>/dev/null || { echo "netns-test: FAIL: the learner stopped when the actor host went away" >&2; exit 1; }
  echo "$before" >"$work/before-reconnect"
  start_actor_host
  rc=0; wait_crossed $((before + 5)) || rc=$?
  ((rc != 2)) || too_short "the actor host came back"
  ((rc == 0)) || { echo "netns-test: FAIL: trajectories did not resume after the actor host came back" >&2; tail -n 20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
  echo "netns-test: trajectories resumed ($(crossed) crossed)"
fi

if ((flap)); then
  if ((netns)); then
    wait_crossed 5 || { echo "netns-test: FAIL: no trajectory crossed before the link went down" >&2; tail -n 20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
    ip -n "$ns_a" link set "$veth_a" down
    echo "netns-test: link down after $(crossed) trajectories crossed"
    sleep 12
    kill -0 "$learner" 2>/dev/null || { echo "netns-test: FAIL: the learner stopped while the link was down" >&2; exit 1; }
    before=$(crossed)
    echo "$before" >"$work/before-reconnect"
    ip -n "$ns_a" link set "$veth_a" up
    rc=0; wait_crossed $((before + 5)) || rc=$?
    ((rc != 2)) || too_short "the link came back"
    ((rc == 0)) || { echo "netns-test: FAIL: trajectories did not resume after the link came back" >&2; tail -n 20 "$work/learner.log" "$work/actors.log" >&2; exit 1; }
    echo "netns-test: trajectories resumed after the link came back ($(crossed) crossed)"
  else
    echo "netns-test: --flap needs network namespaces; skipped the link flap"
  fi
fi

status=0
wait "$learner" || status=$?
if ((status != 0)); then
  echo "netns-test: FAIL: the learner exited with $status" >&2; tail -n 30 "$work/learner.log" >&2; exit 1
fi
# The learner's bridge sends "end" on the way out: the actor host stops by itself.
for _ in $(seq 100); do kill -0 "$actor_host" 2>/dev/null || break; sleep 0.1; done
if kill -0 "$actor_host" 2>/dev/null; then
  echo "netns-test: FAIL: the actor host did not stop at the end of the run" >&2; exit 1
fi
wait "$actor_host" || { echo "netns-test: FAIL: the actor host exited with an error" >&2; tail -n 20 "$work/actors.log" >&2; exit 1; }

for r in ${refused_hosts[@]+"${refused_hosts[@]}"}; do
  name=${r%%:*} pid=${r#*:}
  if wait "$pid"; then echo "netns-test: FAIL: host $name was let in (it exited 0)" >&2; tail -n 20 "$work/$name.log" >&2; exit 1; fi
  if grep -q "no run found" "$work/$name.log" && [[ ! -e "$work/$name/bridge.json" ]]; then
    echo "netns-test: ok: host $name was refused (it found no run, joined nothing)"
  else
    echo "netns-test: FAIL: host $name did not fail as a refused host should" >&2; tail -n 20 "$work/$name.log" >&2; exit 1
  fi
done
if ((intruders)); then
  wait "$intruder" || { echo "netns-test: FAIL: the intruder host exited with an error" >&2; tail -n 20 "$work/intruder.log" >&2; exit 1; }
fi

s="$work/learner/summary.json" b="$work/learner/bridge.json"
fail=0
check() { if [[ "$(json "$2" "$3" 2>/dev/null)" == 1 ]]; then echo "netns-test: ok: $1"; else echo "netns-test: FAIL: $1" >&2; fail=1; fi; }
if ((${#refused_hosts[@]})); then
  check "the learner's host counted the refused handshakes" "$b" "j['refused_handshakes'] >= 1"
fi
a='j["actors"]'
check "remote actors 100 and 101 delivered trajectories to the learner" "$s" "all($a[k]['trajectories'] > 3 for k in ('100', '101'))"
check "remote actors acted with advancing weights (weights crossed)" "$s" "all($a[k]['max_version'] > $a[k]['min_version'] for k in ('100', '101'))"
remote_ids="['100', '101']"; if ((hostile)); then remote_ids="['100', '101', '200']"; fi
check "the learner's bridge carried them (its counters hold the remote ids only)" "$b" "sorted(j['by_actor']) == $remote_ids"
check "the learner's local actor trained too" "$s" "$a['0']['trajectories'] > 0"
check "the actor host received weights over the link" "$work/actors/bridge.json" "j['weights'] > 1"
if ((!hostile && !intruders && !disconnect && !flap)); then
  check "the actor host's actors ran evaluations the learner addressed to them" "$work/actors/bridge.json" "j['eval_requests'] > 0 and j['eval_reports'] > 0"
  check "their reports reached the learner, none refused" "$b" "j['eval_reports'] > 0 and j['refused_eval_reports'] == 0"
  rows=$(python3 -c 'import csv,sys; print(" ".join(r[0] for r in list(csv.reader(open(sys.argv[1])))[1:]))' "$work/learner/metrics.csv")
  want=$(seq -s ' ' 100 100 "$episodes")
  if [[ "$rows" == "$want" ]]; then echo "netns-test: ok: every evaluation point's row, once, in order"; else echo "netns-test: FAIL: rows $rows, expected $want" >&2; fail=1; fi
fi
if ((disconnect)); then check "the actor host was seen joining twice" "$b" "j['hosts_joined'] >= 2"; fi
if ((intruders)); then
  check "nothing reached the learner host's keys (weights, end) from a host" "$b" "j['foreign_writes'] == 0"
  check "the intruder's trajectories outside its own ids were refused and counted" "$b" "j['refused_by_host']['intruder']['outside_range'] == 20"
  check "no trajectory posing as nt got in (none carries the intruder's version marker)" "$b" "all(a['max_version'] < 0xBAD00000 for a in j['by_actor'].values())"
  check "nt's announcement stood (no token posing as nt got in)" "$b" "'nt' not in j['refused_by_host'] and j['refused_announcements'] == 0"
  if grep -q "intrude: sent" "$work/intruder.log"; then echo "netns-test: ok: the intruder sent its forgeries"; else echo "netns-test: FAIL: the intruder sent nothing" >&2; fail=1; fi
fi
if ((hostile)); then
  h='j["refused"]["by_actor"]["200"]'
  for r in action mu_invalid mu_sum mu_taken reward flag terminal_not_last episode view_slot sequence layout; do
    check "the learner refused the hostile actor's 3 trajectories breaking rule $r" "$s" "$h.get('$r') == 3"
  done
  check "the hostile actor's honest trajectories were taken in" "$s" "j['actors']['200']['trajectories'] == 12"
  check "its trajectories claiming an id outside its range were refused by the bridge" "$b" "j['refused_by_host']['intruder']['outside_range'] == 3"
  check "remote actors 100 and 101 kept training" "$s" "all(j['actors'][k]['trajectories'] > 3 for k in ('100', '101'))"
fi
if ((flap && netns)); then check "the learner saw the host leave and rejoin" "$b" "j['hosts_left'] >= 1 and j['hosts_joined'] >= 2"; fi
residue=$(ls /dev/shm 2>/dev/null | grep -c "$run_id" || true)
if ((residue == 0)); then echo "netns-test: ok: no shared-memory residue"; else echo "netns-test: FAIL: $residue shared-memory files of the run left in /dev/shm" >&2; fail=1; fi
((fail == 0)) || exit 1
echo "netns-test: PASS ($([[ $netns == 1 ]] && echo "two network namespaces" || echo "loopback"), $([[ $auth == password ]] && echo "user/password" || echo "mutual TLS"), $(json "$b" 'j["trajectories"]') trajectories and $(json "$b" 'j["weights"]') weights crossed)"
