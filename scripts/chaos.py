#!/usr/bin/env python3
"""One distributed run under a schedule of faults drawn from a seed (docs/reliability.md).

The learner (2 local actors) runs in one network namespace and an actor host (navrl-bridge
actors, mutual TLS) in another, joined by a veth pair, as in scripts/netns-test.sh; the
learner's run folder lies on a tmpfs of its own so that its disk can be filled. The faults, in
an order and at training-episode points drawn from --seed, one after the other:

  actor_kill       a local actor SIGKILLed
  actor_stop       a local actor SIGSTOPped until the round goes on without it (a straggler) and
                   3 s more, at most --stop-seconds, then continued
  link_cut         the actor host's link taken down for --cut-seconds, then up again
  malformed_burst  a host with a valid certificate sends trajectories breaking each rule the
                   learner checks (navrl-bridge actors --hostile)
  full_disk        the run folder's disk filled before a checkpoint, freed once the learner
                   says the checkpoint could not be written
  learner_kill     the learner SIGKILLed, then started again with --resume

It prints two tables (each fault: when, what the system did, how long it took to recover; the
trajectories and episodes counted on each side) and checks them against the rules of
docs/reliability.md: exit status 1 when a rule is broken or the run does not complete. With
--baseline it first trains the same run without faults and compares the test success.

Where network namespaces or a tmpfs mount are not allowed (not root), it says so, runs both
sides on 127.0.0.1 and leaves out the faults that need them.

  scripts/chaos.py [--short] [--seed S] [--episodes N] [--baseline] [--keep DIR] [--table FILE]
"""

import argparse
import datetime
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FAULTS = ["actor_kill", "actor_stop", "link_cut", "malformed_burst", "full_disk", "learner_kill"]
# What navrl-bridge's hostile source sends (bridge/src/hostile.rs): `HOSTILE_EACH` trajectories
# breaking each rule the learner checks, then the same number claiming an id outside its range
# (refused by the learner-side bridge), then honest ones.
HOSTILE_RULES = ["action", "mu_invalid", "mu_sum", "mu_taken", "reward", "flag", "terminal_not_last",
                 "episode", "view_slot", "sequence", "layout"]
HOSTILE_EACH = 3
REMOTE_OFFSET, HOSTILE_OFFSET = 100, 200


class Fail(Exception):
    """A rule broken or a step that did not happen: the message says which."""


def log(msg):
    print(f"chaos: {msg}", flush=True)


def read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def log_time(line):
    """The UTC time of a tracing log line, as seconds since the epoch (None if it has none)."""
    m = re.match(r"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d+)Z", line)
    if not m:
        return None
    return datetime.datetime.strptime(m.group(1)[:26], "%Y-%m-%dT%H:%M:%S.%f").replace(tzinfo=datetime.timezone.utc).timestamp()


class Log:
    """A process's log file, searched for lines after a moment."""

    def __init__(self, path):
        self.path = path

    def lines_after(self, t, pattern):
        try:
            text = self.path.read_text(errors="replace")
        except OSError:
            return []
        out = []
        for line in text.splitlines():
            lt = log_time(line)
            if lt is not None and lt >= t and re.search(pattern, line):
                out.append((lt, line))
        return out

    def wait_for(self, t, pattern, timeout, alive=None):
        """The time of the first line after `t` matching `pattern`, waiting up to `timeout` s."""
        end = time.time() + timeout
        while True:
            # Looked at once even when the time is already up: the line may be there.
            found = self.lines_after(t, pattern)
            if found:
                return found[0][0]
            if time.time() >= end or (alive is not None and not alive()):
                return None
            time.sleep(0.2)


class Net:
    """Two network namespaces joined by a veth pair, or loopback where they are not allowed."""

    def __init__(self, tag, force_loopback):
        self.tag = tag
        self.ns_l, self.ns_a = f"navrl-cl{tag}", f"navrl-ca{tag}"
        self.veth_l, self.veth_a = f"ncl{tag}", f"nca{tag}"
        self.netns = False
        if not force_loopback and subprocess.run(["ip", "netns", "add", self.ns_l], capture_output=True).returncode == 0:
            self.netns = True
            sh = lambda *a: subprocess.run(["ip", *a], check=True, capture_output=True)
            sh("netns", "add", self.ns_a)
            sh("link", "add", self.veth_l, "type", "veth", "peer", "name", self.veth_a)
            sh("link", "set", self.veth_l, "netns", self.ns_l)
            sh("link", "set", self.veth_a, "netns", self.ns_a)
            sh("-n", self.ns_l, "addr", "add", "10.232.0.1/24", "dev", self.veth_l)
            sh("-n", self.ns_a, "addr", "add", "10.232.0.2/24", "dev", self.veth_a)
            for n in (self.ns_l, self.ns_a):
                sh("-n", n, "link", "set", "lo", "up")
            sh("-n", self.ns_l, "link", "set", self.veth_l, "up")
            sh("-n", self.ns_a, "link", "set", self.veth_a, "up")
            self.addr, self.port = "10.232.0.1", 7447
            self.in_l, self.in_a = ["ip", "netns", "exec", self.ns_l], ["ip", "netns", "exec", self.ns_a]
        else:
            self.addr, self.port = "127.0.0.1", 20000 + int(tag) % 20000
            self.in_l, self.in_a = [], []

    def link(self, up):
        subprocess.run(["ip", "-n", self.ns_a, "link", "set", self.veth_a, "up" if up else "down"], check=True)

    def remove(self):
        if self.netns:
            for n in (self.ns_l, self.ns_a):
                subprocess.run(["ip", "netns", "del", n], capture_output=True)


class Disk:
    """A size-limited tmpfs for the learner's run folder (None where mounting is not allowed)."""

    def __init__(self, path, size_mb):
        path.mkdir(parents=True)
        self.path = path
        self.mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_mb}m", "tmpfs", str(path)], capture_output=True).returncode == 0
        self.filler = path / "filler"

    def fill(self, leave_bytes):
        """Fills the disk but `leave_bytes` (the write that fills it fails with ENOSPC)."""
        st = os.statvfs(self.path)
        free = st.f_bavail * st.f_frsize
        want = max(0, free - leave_bytes)
        with open(self.filler, "wb") as f:
            chunk = b"\0" * (1 << 20)
            while want > 0:
                n = min(want, len(chunk))
                try:
                    f.write(chunk[:n])
                    f.flush()
                except OSError:
                    break
                want -= n
        st = os.statvfs(self.path)
        return st.f_bavail * st.f_frsize

    def free(self):
        self.filler.unlink(missing_ok=True)

    def remove(self):
        if self.mounted:
            subprocess.run(["umount", "-l", str(self.path)], capture_output=True)


def dir_bytes(path):
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


class Run:
    """The learner, its actor host and the faults, in one work folder."""

    def __init__(self, a, work, name, faults):
        self.a, self.work, self.name = a, work, name
        self.tag = str(os.getpid() % 100000) + name[0]
        self.run_id = f"chaos{self.tag}-{random.Random(a.seed).randrange(1 << 24):06x}"
        self.net = Net(self.tag, os.environ.get("NAVRL_CHAOS_LOOPBACK") == "1")
        self.disk = Disk(work / "disk", a.disk_mb)
        self.run_dir = self.disk.path / "run"
        self.faults = faults
        self.procs = []
        self.learner = None
        self.learner_log = Log(work / "learner.log")
        self.rows_before_kill = None
        self.results = []
        self.lives = []  # the learner-side bridge's counters of each learner life

    # -- processes ---------------------------------------------------------------------------
    def spawn(self, cmd, logfile, env=None):
        f = open(logfile, "ab")
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        self.procs.append(p)
        return p

    def env(self):
        e = dict(os.environ)
        e.setdefault("RUST_LOG", "info")
        return e

    def certs(self):
        c = self.work / "certs"
        subprocess.run([str(self.a.bin / "navrl-bridge"), "certs", "--out", str(c), "--learner-host", self.net.addr,
                        "--actor-host", "chaos", "--actor-host", "hostile"], check=True, capture_output=True)
        return c

    def start_learner(self, resume):
        a = self.a
        cmd = [*self.net.in_l, str(a.bin / "learner"), "train", "--quiet", "--actors", "2", "--run-id", self.run_id,
               "--out", str(self.run_dir), "--config", str(self.certs_dir / "learner-host.toml")]
        for c in a.config:
            cmd += ["--config", str(c)]
        if a.map:
            cmd += ["--map", a.map]
        cmd += ["--set", f"run.seed={a.seed}", "--set", f"protocol.train_episodes={a.episodes}",
                "--set", f"protocol.eval_every={a.eval_every}", "--set", f"protocol.checkpoint_every={a.checkpoint_every}",
                "--set", f'remote.listen=["{self.endpoint}"]']
        for s in a.set:
            cmd += ["--set", s]
        if resume:
            cmd.append("--resume")
        with open(self.learner_log.path, "a") as f:
            f.write(f"---- chaos: learner {'resumed' if resume else 'started'} at {time.time():.3f}\n")
        self.learner = self.spawn(cmd, self.learner_log.path, self.env())

    def start_host(self, tag, offset, count, extra, out):
        cmd = [*self.net.in_a, str(self.a.bin / "navrl-bridge"), "actors", "--connect", self.endpoint,
               "--config", str(self.certs_dir / f"actor-host-{tag}.toml"), "--actors", str(count),
               "--actor-id-offset", str(offset), "--out", str(out), "--set", "remote.connect_timeout_s=120", *extra]
        return self.spawn(cmd, self.work / f"{out.name}.log", self.env())

    def learner_alive(self):
        return self.learner is not None and self.learner.poll() is None

    def last_row(self):
        """The training episode of metrics.csv's last row (0 before the first)."""
        try:
            lines = (self.run_dir / "metrics.csv").read_text().strip().splitlines()
        except OSError:
            return 0
        for line in reversed(lines[1:]):
            first = line.split(",", 1)[0]
            if first.isdigit():
                return int(first)
        return 0

    def actor_pid(self, k):
        pids = read_json(self.run_dir / "actors.json") or []
        return pids[k] if k < len(pids) else None

    # -- the run -----------------------------------------------------------------------------
    def setup(self):
        if not self.net.netns:
            log("network namespaces are not allowed here (ip netns add failed): both sides on 127.0.0.1, no link cut")
        if not self.disk.mounted:
            log("mounting a tmpfs is not allowed here: the run folder is a plain folder, no full disk")
        self.certs_dir = self.certs()
        self.endpoint = f"tls/{self.net.addr}:{self.net.port}"
        self.host = self.start_host("chaos", REMOTE_OFFSET, self.a.remote_actors, [], self.work / "host")
        self.t0 = time.time()
        self.start_learner(resume=False)

    def run(self):
        self.setup()
        rng = random.Random(self.a.seed)
        lo, hi = self.a.episodes * 0.08, self.a.episodes * self.a.fault_span
        points = sorted(rng.uniform(lo, hi) for _ in self.faults)
        for fault, point in zip(self.faults, points):
            if not self.wait_episode(point):
                raise Fail(f"the run ended (or stopped) before episode {point:.0f}, where {fault} was due")
            if not self.runnable(fault):
                self.results.append(dict(fault=fault, at_s=None, episode=self.last_row(), did=self.skip_reason(fault), recovered_s=None))
                continue
            t = time.time()
            row = self.last_row()
            log(f"{fault} at episode {row} ({t - self.t0:.0f} s)")
            did, recovered = getattr(self, fault)(rng)
            self.results.append(dict(fault=fault, at_s=t - self.t0, episode=row, did=did, recovered_s=recovered))
            log(f"  {did}; recovered after {recovered:.1f} s" if recovered is not None else f"  {did}")
        status = self.learner.wait()
        if status != 0:
            raise Fail(f"the learner exited with {status} (see {self.learner_log.path})")
        self.wall = time.time() - self.t0
        self.stop_hosts()

    def runnable(self, fault):
        return not ((fault == "link_cut" and not self.net.netns) or (fault == "full_disk" and not self.disk.mounted))

    def skip_reason(self, fault):
        return "not injected: " + ("no network namespaces here" if fault == "link_cut" else "no tmpfs mount here")

    def wait_episode(self, point):
        while self.last_row() < point:
            if not self.learner_alive():
                return False
            time.sleep(0.2)
        return True

    def stop_hosts(self):
        # The learner's bridge says "end" on the way out: the hosts stop by themselves.
        for p in self.procs:
            if p is self.learner:
                continue
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.terminate()

    # -- the faults: each returns (what the system did, seconds to recover) --------------------
    def actor_kill(self, rng):
        k = rng.randrange(2)
        pid = self.actor_pid(k)
        t = time.time()
        os.kill(pid, signal.SIGKILL)
        r = self.learner_log.wait_for(t, rf'exited; restarting it.*\bid="?{k}\b', 60, self.learner_alive)
        if r is None:
            raise Fail(f"actor {k} (pid {pid}) was killed and the learner did not restart it within 60 s")
        new = self.actor_pid(k)
        return f"actor {k} (pid {pid}) restarted as pid {new}", r - t

    def actor_stop(self, rng):
        k = rng.randrange(2)
        pid = self.actor_pid(k)
        t = time.time()
        os.kill(pid, signal.SIGSTOP)
        # Stopped until the round goes on without it, and 3 s of that, at most --stop-seconds:
        # a fixed long stop could outlast a fast run, whose end then kills the stopped actor.
        seen = self.learner_log.wait_for(t, rf"a straggler.*\bactor={k}\b", self.a.stop_seconds, self.learner_alive)
        time.sleep(min(3.0, max(0.0, t + self.a.stop_seconds - time.time())) if seen else 0.0)
        try:
            os.kill(pid, signal.SIGCONT)
        except ProcessLookupError:
            # The learner found it hung and killed it while it was stopped: the replacement
            # is checked below.
            pass
        tc = time.time()
        s = self.learner_log.lines_after(t, rf"a straggler.*\bactor={k}\b")
        replaced = self.learner_log.lines_after(t, rf'not answering.*\bid="?{k}\b')
        rows = self.rows_between(t, tc)
        if replaced:
            r = self.learner_log.wait_for(tc, rf'exited; restarting it.*\bid="?{k}\b', 60)
            did = f"actor {k} a straggler after {s[0][0] - t:.1f} s, replaced after {replaced[0][0] - t:.1f} s; {rows} metrics rows while stopped"
            return did, (r - tc) if r else None
        r = self.learner_log.wait_for(tc, rf"heard from again.*\bactor={k}\b", 60, self.learner_alive)
        if not s:
            raise Fail(f"actor {k} was stopped {self.a.stop_seconds} s and never counted as a straggler")
        if r is None:
            raise Fail(f"actor {k} was continued and the round did not take it back within 60 s")
        return f"actor {k} a straggler after {s[0][0] - t:.1f} s (round went on without it: {rows} metrics rows while stopped); heard from again after SIGCONT", r - tc

    def bridged(self):
        return (read_json(self.run_dir / "bridge.json") or {}).get("trajectories", 0)

    def rows_between(self, t1, t2):
        return len([1 for lt, _ in self.learner_log.lines_after(t1, r"evaluation episode=") if lt <= t2])

    def link_cut(self, rng):
        t = time.time()
        self.net.link(False)
        time.sleep(self.a.cut_seconds)
        self.net.link(True)
        tu = time.time()
        rows = self.rows_between(t, tu)
        # Zenoh's lease (10 s) decides when the learner's side sees the host go; with a short
        # cut that can be after the link is back, just before it rejoins.
        left = self.learner_log.wait_for(t, r"actor host left", 30, self.learner_alive)
        if left is None:
            # Not seen leaving: recovered when its trajectories flow again.
            before = self.bridged()
            r = None
            while time.time() < tu + 90 and self.learner_alive():
                if self.bridged() > before:
                    r = time.time()
                    break
                time.sleep(0.2)
            if r is None:
                raise Fail("no trajectory crossed within 90 s of the link coming back")
            return f"host not seen leaving (the cut was shorter than Zenoh's lease), {rows} metrics rows meanwhile; its trajectories flowed again", r - tu
        r = self.learner_log.wait_for(max(tu, left), r"actor host joined", 90, self.learner_alive)
        if r is None:
            raise Fail("the actor host did not rejoin within 90 s of the link coming back")
        return f"host seen leaving after {left - t:.1f} s, {rows} metrics rows meanwhile; rejoined", r - tu

    def malformed_burst(self, rng):
        t = time.time()
        self.hostile = self.start_host("hostile", HOSTILE_OFFSET, 1, ["--hostile"], self.work / "hostile")
        # The learner logs the first refusal of each (actor, reason) by name.
        seen = {}
        end = t + 120
        while time.time() < end and len(seen) < len(HOSTILE_RULES):
            for lt, line in self.learner_log.lines_after(t, rf"\bactor={HOSTILE_OFFSET}\b.*\breason="):
                m = re.search(r"\breason=\"?([a-z_]+)", line)
                if m:
                    seen.setdefault(m.group(1), lt)
            time.sleep(0.2)
        missing = [r for r in HOSTILE_RULES if r not in seen]
        if missing:
            raise Fail(f"the hostile host's malformed trajectories: no refusal logged for {', '.join(missing)} within 120 s")
        self.burst_span = (t, max(seen.values()))
        return f"refused for each of the {len(HOSTILE_RULES)} rules, each reason logged once; training went on", max(seen.values()) - t

    def full_disk(self, rng):
        ckpts = sorted((self.run_dir / "checkpoints").glob("ep*"))
        size = dir_bytes(ckpts[-1]) if ckpts else 1 << 20
        t = time.time()
        left = self.disk.fill(max(64 << 10, size // 4))
        r = self.learner_log.wait_for(t, r"could not write the checkpoint", 600, self.learner_alive)
        if r is None:
            self.disk.free()
            if not self.learner_alive():
                raise Fail(f"the learner stopped on the full disk (exit {self.learner.poll()}) instead of skipping the checkpoint")
            raise Fail("the disk was full and no checkpoint failed within 600 s")
        self.disk.free()
        freed = time.time()
        ok = self.learner_log.wait_for(freed, r"checkpoint written", 600, self.learner_alive)
        line = self.learner_log.lines_after(t, r"could not write the checkpoint")[0][1]
        point = re.search(r"episode (\d+)", line).group(1)
        if ok is None:
            raise Fail("no checkpoint was written after the disk was freed")
        return f"checkpoint {point} not written ({left >> 10} KB free), the previous kept, training went on; the next one written", ok - freed

    def learner_kill(self, rng):
        pids = [p for p in (read_json(self.run_dir / "actors.json") or []) if p]
        row = self.last_row()
        t = self.kill_time = time.time()
        self.learner.send_signal(signal.SIGKILL)
        self.learner.wait()
        gone = None
        while time.time() < t + 30:
            if not any(Path(f"/proc/{p}").exists() and "zombie" not in Path(f"/proc/{p}/status").read_text(errors="ignore").lower() for p in pids):
                gone = time.time() - t
                break
            time.sleep(0.1)
        if gone is None:
            raise Fail(f"the local actors {pids} were still running 30 s after the learner's SIGKILL")
        time.sleep(1.0)
        self.lives.append(read_json(self.run_dir / "bridge.json") or {})
        latest = (self.run_dir / "checkpoints" / "latest").read_text().strip()
        ckpt = read_json(self.run_dir / "checkpoints" / latest / "progress.json")
        self.kill_row, self.kill_ckpt = row, (ckpt or {}).get("episodes", 0)
        # When the restored checkpoint was written: what the dead learner counted after it is lost.
        written = self.learner_log.lines_after(0, rf"checkpoint written dir=\S*/{re.escape(latest)}\b")
        self.kill_ckpt_time = written[-1][0] if written else 0.0
        tr = time.time()
        self.start_learner(resume=True)
        r = self.learner_log.wait_for(tr, r"evaluation episode=", 300, self.learner_alive)
        if r is None:
            raise Fail("the resumed learner wrote no metrics row within 300 s")
        # The hosts were not told the run ended: they wait and join the resumed learner.
        joined = self.learner_log.wait_for(tr, r"actor host joined host=\"chaos\"", tr + 60 - time.time(), self.learner_alive)
        if joined is None:
            raise Fail("the actor host did not join the resumed learner within 60 s")
        return (f"local actors gone {gone:.1f} s after it; resumed from the checkpoint of episode {self.kill_ckpt} "
                f"(last row before: {row}); actor host rejoined {joined - tr:.1f} s after the restart"), max(r, joined) - t


def summary_tables(run, a):
    """The counts on each side, and the rule checks; returns (markdown, failures)."""
    s = read_json(run.run_dir / "summary.json") or {}
    b = read_json(run.run_dir / "bridge.json") or {}
    h = read_json(run.work / "host" / "bridge.json") or {}
    lives = run.lives + [b]
    actors = s.get("actors", {})
    refused = s.get("refused", {})
    fails = []

    def acc(ids):
        return sum(actors.get(str(i), {}).get("trajectories", 0) for i in ids)

    remote_ids = list(range(REMOTE_OFFSET, REMOTE_OFFSET + a.remote_actors))
    host_sent = sum(h.get("by_actor", {}).get(str(i), {}).get("trajectories", 0) for i in remote_ids)
    bridged = sum(l.get("by_actor", {}).get(str(i), {}).get("trajectories", 0) for l in lives for i in remote_ids)
    by_actor_refused = refused.get("by_actor", {})
    hostile_refused = sum(by_actor_refused.get(str(HOSTILE_OFFSET), {}).values()) if isinstance(by_actor_refused.get(str(HOSTILE_OFFSET)), dict) else by_actor_refused.get(str(HOSTILE_OFFSET), 0)
    outside = sum(l.get("refused_by_host", {}).get("hostile", {}).get("outside_range", 0) for l in lives)
    t = s.get("transport", {})
    def sent(logfile, ids):
        # Each actor logs its own count when it stops cleanly; a SIGKILLed one logs nothing.
        try:
            text = Path(logfile).read_text(errors="replace")
        except OSError:
            return 0
        return sum(int(m.group(2)) for m in re.finditer(r"actor\{id=(\d+)\}: stopping sent=(\d+)", text) if int(m.group(1)) in ids)

    local_sent = sent(run.learner_log.path, [0, 1])
    remote_sent = sent(run.work / "host.log", remote_ids)
    ids = f"id {remote_ids[0]}" if len(remote_ids) == 1 else f"ids {remote_ids[0]}–{remote_ids[-1]}"
    rows = [
        ("local actors 0, 1", "sent (each actor's own count when it stopped; a SIGKILLed one's are not known)", local_sent),
        ("learner", "accepted from the local actors", acc([0, 1])),
        (f"actor host ({ids})", "sent by its actors (their own count)", remote_sent),
        (f"actor host ({ids})", "put on the link (its bridge.json)", host_sent),
        ("learner-side bridges", "received from the actor host (all learner lives)", bridged),
        ("learner", "accepted from the actor host", acc(remote_ids)),
        ("link", "lost on the link (put − received)", host_sent - bridged),
        ("learner", "received but not in the final count (taken in after the last checkpoint by the learner that died, or after the end)", bridged - acc(remote_ids)),
        ("hostile host (id 200)", "refused by the learner (broken rules)", hostile_refused),
        ("hostile host (id 200)", "refused by the bridge (id outside its range)", outside),
        ("hostile host (id 200)", "honest ones accepted", acc([HOSTILE_OFFSET])),
        ("learner", "refused in all (summary.json refused.total)", refused.get("total", 0)),
        ("learner", "skipped sequence numbers (inbox overwrote them)", t.get("dropped", 0)),
        ("learner", "trajectories after the end (episodes in progress, not counted)", s.get("trajectories_after_end", 0)),
        ("learner", "actor restarts seen", t.get("actor_restarts", 0)),
        ("learner", "stragglers counted", t.get("stragglers", 0)),
        ("learner", "training episodes counted", s.get("train_episodes", 0)),
    ]
    if hasattr(run, "kill_row"):
        # The last row is a lower bound on the episodes at the kill: a checkpoint written after
        # that row (its batch crossed the point) stands for more episodes than the row.
        rows.append(("learner", f"episodes trained again after its SIGKILL, at least (last row {run.kill_row} − checkpoint {run.kill_ckpt}, 0 if the checkpoint came after the row)", max(0, run.kill_row - run.kill_ckpt)))
    # Refusals counted after the restored checkpoint by a learner that then died are lost with it.
    burst = getattr(run, "burst_span", None)
    lost_refusals = bool(burst and hasattr(run, "kill_ckpt_time") and burst[0] < run.kill_time and run.kill_ckpt_time < burst[1])
    if lost_refusals:
        rows.append(("learner", "hostile refusals counted by the learner that died before its next checkpoint (lost with it)",
                     len(HOSTILE_RULES) * HOSTILE_EACH - hostile_refused))
    md = ["| side | what | count |", "|---|---|---:|"] + [f"| {w} | {x} | {n} |" for w, x, n in rows]

    # The rules (docs/reliability.md).
    if s.get("train_episodes") != a.episodes:
        fails.append(f"the run counted {s.get('train_episodes')} training episodes, not {a.episodes}")
    injected = {r["fault"] for r in run.results if r["at_s"] is not None}
    if "malformed_burst" in injected:
        want = len(HOSTILE_RULES) * HOSTILE_EACH
        if lost_refusals:
            # The learner that counted them died before its next checkpoint: the counts went with it.
            if not 0 <= hostile_refused <= want:
                fails.append(f"the learner refused {hostile_refused} of the hostile host's trajectories, more than the {want} that break a rule")
        elif hostile_refused != want:
            fails.append(f"the learner refused {hostile_refused} of the hostile host's trajectories, the plan breaks a rule in {want}")
        if refused.get("total", 0) != hostile_refused:
            fails.append(f"the learner refused {refused.get('total')} trajectories in all; only the hostile host's {hostile_refused} broke a rule")
        if outside != HOSTILE_EACH:
            fails.append(f"the bridge refused {outside} trajectories outside the hostile host's ids, not {HOSTILE_EACH}")
    elif refused.get("total", 0) != 0:
        fails.append(f"{refused.get('total')} trajectories refused with no hostile host")
    if acc(remote_ids) > bridged:
        fails.append(f"the learner accepted {acc(remote_ids)} remote trajectories, more than the bridges received ({bridged})")
    if bridged > host_sent:
        fails.append(f"the bridges received {bridged} remote trajectories, more than the host sent ({host_sent})")
    if host_sent - bridged > 0 and not ({"link_cut", "learner_kill"} & injected):
        fails.append(f"{host_sent - bridged} remote trajectories lost with no link cut or learner death")
    if hasattr(run, "kill_row") and run.kill_row - run.kill_ckpt > a.checkpoint_every:
        fails.append(f"the learner's death lost at least {run.kill_row - run.kill_ckpt} episodes, more than checkpoint_every ({a.checkpoint_every})")
    if acc([0, 1]) == 0 or acc(remote_ids) == 0:
        fails.append("the local or remote actors trained nothing")
    residue = [f for f in os.listdir("/dev/shm") if run.run_id in f]
    if residue:
        fails.append(f"{len(residue)} shared-memory files of the run left in /dev/shm")
    return "\n".join(md), s, fails


def fault_table(run):
    md = ["| # | fault | at (s) | at episode | what the system did | recovered after (s) |", "|---:|---|---:|---:|---|---:|"]
    for i, r in enumerate(run.results, 1):
        at = f"{r['at_s']:.0f}" if r["at_s"] is not None else "–"
        rec = f"{r['recovered_s']:.1f}" if r["recovered_s"] is not None else "–"
        md.append(f"| {i} | {r['fault']} | {at} | {r['episode']} | {r['did']} | {rec} |")
    return "\n".join(md)


def parse():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=1, help="draws the faults' order and points, the actors they hit, and the run's seed")
    p.add_argument("--short", action="store_true", help="the tiny test configuration on the example map (a few minutes)")
    p.add_argument("--episodes", type=int, help="training episodes (default: 12000 short, the protocol's 5000 otherwise)")
    p.add_argument("--config", action="append", default=[], help="more config files for the learner")
    p.add_argument("--set", action="append", default=[], help="more section.key=value overrides for the learner")
    p.add_argument("--map", help="the learner's map (default: the example map with --short, Town 02 otherwise)")
    p.add_argument("--remote-actors", type=int, default=1, help="actors on the actor host")
    p.add_argument("--stop-seconds", type=float, default=30.0, help="the longest the stopped actor stays stopped")
    p.add_argument("--cut-seconds", type=float, default=15.0, help="how long the link stays down (Zenoh's lease is 10 s)")
    p.add_argument("--fault-span", type=float, default=0.6, help="faults fall between 8%% and this share of the episodes")
    p.add_argument("--baseline", action="store_true", help="first the same run without faults, for the success comparison")
    p.add_argument("--keep", type=Path, help="leave the work folders here")
    p.add_argument("--table", type=Path, help="also write the tables (markdown) here")
    a = p.parse_args()
    a.bin = Path(os.environ.get("NAVRL_BIN_DIR", ROOT / "target" / "release"))
    for b in ("learner", "actor", "navrl-bridge"):
        if not (a.bin / b).exists():
            p.error(f"{a.bin / b} missing; build with: cargo build --release --bins")
    if a.short:
        a.config = [ROOT / "tests/fixtures/configs/tiny.toml", *a.config]
        a.map = a.map or str(ROOT / "world/maps/example/map.toml")
        a.episodes = a.episodes or 12000
        a.eval_every, a.checkpoint_every, a.disk_mb = 100, 500, 512
        a.set = ["protocol.eval_episodes=20", *a.set]
    else:
        a.episodes = a.episodes or 5000
        a.eval_every, a.checkpoint_every, a.disk_mb = 100, 500, 1024
    if a.episodes < 4 * a.checkpoint_every:
        p.error(f"--episodes {a.episodes}: at least {4 * a.checkpoint_every} are needed for the faults to fall between checkpoints")
    return a


def main():
    a = parse()
    work = a.keep or Path(tempfile.mkdtemp(prefix="navrl-chaos."))
    work.mkdir(parents=True, exist_ok=True)
    faults = list(FAULTS)
    random.Random(a.seed).shuffle(faults)
    runs = []

    def cleanup():
        for r in runs:
            for p in r.procs:
                if p.poll() is None:
                    try:
                        os.killpg(p.pid, signal.SIGCONT)
                        os.killpg(p.pid, signal.SIGTERM)
                    except ProcessLookupError:
                        pass
            time.sleep(0.5)
            for p in r.procs:
                if p.poll() is None:
                    try:
                        os.killpg(p.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
            r.disk.remove()
            r.net.remove()
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    try:
        baseline = None
        if a.baseline:
            log("baseline: the same run without faults")
            b = Run(a, work / "baseline", "baseline", [])
            runs.append(b)
            b.run()
            baseline = read_json(b.run_dir / "summary.json")
            shutil.copytree(b.run_dir, work / "baseline-run", dirs_exist_ok=True)
            b.disk.remove()
        log(f"faults in the order drawn from seed {a.seed}: {', '.join(faults)}")
        r = Run(a, work / "faults", "faults", faults)
        runs.append(r)
        r.run()
        counts, s, fails = summary_tables(r, a)
        out = [f"Seed {a.seed}, {a.episodes} training episodes, wall {r.wall:.0f} s, "
               f"{'two network namespaces' if r.net.netns else 'loopback'}.", "", fault_table(r), "", counts, ""]
        succ = s.get("test_success_rate")
        if baseline:
            out.append(f"Test success {succ:.2f} under faults, {baseline.get('test_success_rate'):.2f} without (same seed; "
                       f"that run's learner wall time {baseline.get('wall_seconds', 0):.0f} s).")
        else:
            out.append(f"Test success {succ:.2f} under faults.")
        text = "\n".join(out)
        print(text)
        if a.table:
            a.table.write_text(text + "\n")
        shutil.copytree(r.run_dir, work / "faults-run", dirs_exist_ok=True)
        for f in fails:
            print(f"chaos: FAIL: {f}", file=sys.stderr)
        if fails:
            return 1
        log("PASS: the run completed and nothing was lost but what the rules allow")
        return 0
    except Fail as e:
        print(f"chaos: FAIL: {e}", file=sys.stderr)
        for r in runs:
            try:
                tail = r.learner_log.path.read_text(errors="replace").splitlines()[-25:]
                print("--- learner.log (last lines) ---\n" + "\n".join(tail), file=sys.stderr)
            except OSError:
                pass
        return 1
    finally:
        for r in runs:
            if r.disk.mounted and (r.run_dir.exists()) and a.keep:
                shutil.copytree(r.run_dir, r.work / "run-copy", dirs_exist_ok=True)
        cleanup()


if __name__ == "__main__":
    sys.exit(main())
