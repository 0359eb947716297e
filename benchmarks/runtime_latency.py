"""Is the gaze runtime fast enough for ARI's 30 Hz (a 33.3 ms budget per decision)?

Two measurements, numpy only (what the robot has):

1. **Decision latency** on one core: ``GazeDecider.decide`` (encode the scene, the MLP's
   131-128-64-8 forward pass, softmax confidence, Q-margin, oversight flag, look-at point)
   on simulated scenes, timed with ``time.perf_counter`` around ``decide`` alone, the
   process pinned to one core. Target: p99 < 0.1 ms, i.e. < 0.3 % of the budget.
1b. **The set network's decision latency** with 12 persons in every scene (crowds beyond six,
   docs/design.md#crowds-beyond-six): the same ``GazeDecider.decide`` with a
   :class:`~rlbam.agents.policy_file.SetPolicy` of N = 12 (encode 14 tokens, the per-token encoder,
   pooling and head, confidence, margin, look-at). Target: p99 far inside the 33.3 ms budget
   (under 1 ms, i.e. < 3 %).
2. **Loop jitter** at 30 Hz for ~10 s with the other core kept busy by a spinning process
   pinned to it: each tick's actual start minus its scheduled time, deadline misses, and the
   decision latency inside the paced loop (caches are cold after 33 ms of sleep). Target:
   p99 jitter < 5 ms, no deadline miss. The loop runs twice when the OS allows it: with
   default scheduling (as ``rlbam run`` starts), then with real-time priority SCHED_FIFO
   (as ``chrt -f 10 rlbam run ...`` would start it on the robot).

3. With ``--view``: the live view's effect on the loop (``rlbam run --view``): the 30 Hz loop
   again, without the view and then with it serving a headless Debian chromium that draws every
   frame it gets (the view's server in its thread, the browser a process of its own), the same
   busy core beside; jitter and deadline misses of both, and their ratio.

    python benchmarks/runtime_latency.py [--seconds 10] [--decisions 20000] [--policy POLICY.npz]
        [--set-policy SET.npz] [--no-realtime] [--view] [--previous SRC]

With ``--previous SRC`` (the ``src/`` of another checkout, e.g. ``git worktree add /tmp/lat85
85f7d31``, SRC = /tmp/lat85/src; the flat layout before the re-layout is understood), 1. is also
run on that code, side by side in the same run: one worker process per code version, both pinned
to the runtime core, deciding the same scenes (written here, read back by each version's
``Scene.from_dict``) with the same random weights, in alternating rounds so that both see the same
machine load; p50/p99 of each and their ratio are printed, for ``GazeDecider.decide`` and for the
runtime's whole tick on a fresh frame (``DecisionCore.step``: cue filter, policy, dwell rule,
oversight; code without a DecisionCore had its loop call ``decide``, and that is timed instead).

Without ``--policy`` it uses an MLP of the exported DQL's shape with seeded random weights, and
without ``--set-policy`` a set network of the default shape with seeded random weights
(latency does not depend on the weights' values).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

from rlbam.world.observation import OBS_DIM
from rlbam.agents.policy_file import MLPPolicy, SetPolicy
from rlbam.runtime.decision import GazeDecider
from rlbam.runtime.loop import RuntimeConfig, run
from rlbam.runtime.sinks import JsonlSink
from rlbam.runtime.sources import SimulatorSource
from rlbam.world.simulator import SCENARIOS, simulate

BUDGET_MS = 1000.0 / 30.0
LATENCY_TARGET_MS = 0.1
SET_LATENCY_TARGET_MS = 1.0
CROWD = 12
JITTER_TARGET_MS = 5.0
BUSY_LOOP = "while True: pass"


def random_policy(seed: int = 0) -> MLPPolicy:
    rng = np.random.default_rng(seed)
    sizes = [OBS_DIM, 128, 64, 8]
    return MLPPolicy([rng.normal(0.0, 0.3, (a, b)) for a, b in zip(sizes, sizes[1:])],
                     [rng.normal(0.0, 0.1, b) for b in sizes[1:]])


def random_set_policy(seed: int = 0) -> SetPolicy:
    from rlbam.agents.set_q import SetQConfig, initial_params

    return SetPolicy(initial_params(SetQConfig(seed=seed, max_persons=CROWD)), max_persons=CROWD)


def crowd_scenes(n: int, persons: int = CROWD) -> list:
    """Frames of the crowd scenario with exactly ``persons`` present."""
    out: list = []
    seed = 0
    while len(out) < n:
        out.extend(s for s in simulate("crowd", 10.0, seed, n_persons=persons) if len(s.persons) == persons)
        seed += 1
    return out[:n]


def cores() -> list[int]:
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return list(range(os.cpu_count() or 1))


def pin(pid: int, core: int) -> bool:
    try:
        os.sched_setaffinity(pid, {core})
        return True
    except (AttributeError, OSError):
        return False


def scenes_with_people(n: int) -> list:
    """Simulated frames with at least one person, from every scenario with people."""
    out = []
    seed = 0
    while len(out) < n:
        for name in SCENARIOS:
            if name != "empty_room":
                out.extend(s for s in SimulatorSource(name, 10.0, seed).scenes if s.persons)
        seed += 1
    return out[:n]


def pct(values_ms: np.ndarray) -> tuple[float, float, float, float]:
    p50, p99 = np.percentile(values_ms, [50, 99])
    return float(p50), float(p99), float(values_ms.max()), float(values_ms.mean())


def bench_latency(policy, n: int, scenes: list | None = None) -> np.ndarray:
    scenes = scenes if scenes is not None else scenes_with_people(min(n, 5000))
    decider = GazeDecider(policy)
    for scene in scenes[:500]:  # warm up
        decider.decide(scene)
    times = np.empty(n)
    perf = time.perf_counter
    for i in range(n):
        scene = scenes[i % len(scenes)]
        start = perf()
        decider.decide(scene)
        times[i] = perf() - start
    return times * 1000.0


def bench_loop(policy, seconds: float, view=None):
    source = SimulatorSource("multiparty", seconds, 1, n_persons=4)
    with open(os.devnull, "w") as devnull:
        sink = JsonlSink(devnull)
        if view is not None:
            from rlbam.runtime.live_view import ViewSink, ViewSource

            source = ViewSource(source)
            sink = ViewSink(sink, view, source)
        return run(policy, source, sink, RuntimeConfig(rate_hz=30.0, duration_s=seconds))


def bench_view(policy, seconds: float, load: str) -> None:
    """The loop without and with the live view and a headless chromium drawing it."""
    import shutil
    import tempfile

    from rlbam.runtime.live_view import LiveView

    base = bench_loop(policy, seconds)
    report_loop(base, seconds, f"no view, {load}", "3a")
    view = LiveView(port=0).start()
    chromium = shutil.which("chromium")
    browser = None
    profile = tempfile.mkdtemp(prefix="rlbam-view-bench-")
    if chromium:
        browser = subprocess.Popen([chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-proxy-server",
                                    f"--user-data-dir={profile}", "--remote-debugging-port=0", view.url],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 20
        while view.clients == 0 and time.monotonic() < deadline:
            time.sleep(0.1)
    try:
        with_view = bench_loop(policy, seconds, view)
    finally:
        if browser is not None:
            browser.terminate()
            browser.wait(10)
        view.close()
        shutil.rmtree(profile, ignore_errors=True)
    who = "a headless chromium" if browser is not None else "no browser (chromium not found)"
    report_loop(with_view, seconds, f"with the live view serving {who}, {load}", "3b")
    print(f"   view: {view.published} frames published, {view.frames_sent} sent, {view.frames_dropped} dropped "
          f"(the browser was busy), {with_view.ticks - base.ticks:+d} ticks against 3a")
    for key in ("p50", "p99", "max"):
        a, b = base.jitter_ms[key], with_view.jitter_ms[key]
        print(f"   jitter {key}: {a:.3f} -> {b:.3f} ms (x{b / a:.2f} with the view)" if a else f"   jitter {key}: {a} -> {b}")


# ------------------------------------------------------------------- --previous: side by side


def _worker(src: str | None, scenes_path: str, core: int) -> tuple[subprocess.Popen, str]:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    stage = os.path.join(os.path.dirname(os.path.abspath(__file__)), "latency_stage.py")
    proc = subprocess.Popen([sys.executable, stage, scenes_path, str(core)], env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    first = proc.stdout.readline()
    if not first:
        proc.wait()
        raise SystemExit(f"the latency worker for {src or 'this code'} failed (exit {proc.returncode})")
    return proc, json.loads(first)["tick"]


def _ask(proc: subprocess.Popen, mode: str, n: int) -> np.ndarray:
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(f"{mode} {n}\n")
    proc.stdin.flush()
    return np.asarray(json.loads(proc.stdout.readline()))


def bench_previous(previous: str, decisions: int, core: int, rounds: int = 20) -> None:
    """1. on this code and on ``previous``'s, alternately in rounds, in one run."""
    import tempfile

    scenes = scenes_with_people(min(decisions, 5000))
    with tempfile.NamedTemporaryFile("w", suffix=".jsonl", delete=False) as handle:
        for scene in scenes:
            handle.write(json.dumps(scene.to_dict()) + "\n")
        scenes_path = handle.name
    workers: list[tuple[str, subprocess.Popen, str]] = []
    try:
        for label, src in (("this code", None), (f"previous ({previous})", previous)):
            proc, tick_what = _worker(src, scenes_path, core)
            workers.append((label, proc, tick_what))
        per_round = max(1, decisions // rounds)
        for mode, what in (("decide", "GazeDecider.decide"), ("tick", "the runtime's tick on a fresh frame")):
            times: dict[str, list[np.ndarray]] = {label: [] for label, _, _ in workers}
            for r in range(rounds):
                order = workers if r % 2 == 0 else workers[::-1]  # neither always goes first
                for label, proc, _ in order:
                    times[label].append(_ask(proc, mode, per_round))
            print()
            print(f"1{'p' if mode == 'decide' else 't'}. {what}, side by side: {rounds} alternating rounds of "
                  f"{per_round} decisions each, both pinned to core {core}, the same {len(scenes)} scenes and weights")
            p50s = {}
            for label, _, tick_what in workers:
                lat = np.concatenate(times[label])
                p50, p99, worst, mean = pct(lat)
                p50s[label] = (p50, p99)
                timed = f" [{tick_what}]" if mode == "tick" else ""
                print(f"   {label:<{max(len(w[0]) for w in workers)}}  p50 {p50:.4f} ms   p99 {p99:.4f} ms   "
                      f"max {worst:.4f} ms   mean {mean:.4f} ms{timed}")
            (now50, now99), (old50, old99) = p50s[workers[0][0]], p50s[workers[1][0]]
            print(f"   this code / previous: p50 x{now50 / old50:.3f}   p99 x{now99 / old99:.3f}"
                  f"   (p50 {'at or below' if now50 <= old50 else 'ABOVE'} the previous code's)")
    finally:
        for _, proc, _ in workers:
            if proc.stdin is not None:
                proc.stdin.close()
            proc.wait(30)
        os.unlink(scenes_path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="length of the 30 Hz loop run (default 10)")
    parser.add_argument("--decisions", type=int, default=20000, help="decisions timed in the latency run (default 20000)")
    parser.add_argument("--policy", default=None, help="an exported policy .npz (default: random weights, DQL shape)")
    parser.add_argument("--set-policy", default=None, help="an exported set-network policy .npz (default: random weights, N = 12)")
    parser.add_argument("--no-realtime", action="store_true", help="skip the second loop run under SCHED_FIFO")
    parser.add_argument("--view", action="store_true", help="also measure the live view's effect on the loop (3.)")
    parser.add_argument("--previous", metavar="SRC",
                        help="the src/ of another checkout (e.g. of 85f7d31): time 1. on it too, side by side "
                             "in alternating rounds, and print the ratio")
    parser.add_argument("--latency-only", action="store_true",
                        help="only the decision latencies (1., 1b. and, with --previous, the side by side)")
    args = parser.parse_args()

    policy = MLPPolicy.load(args.policy) if args.policy else random_policy()
    available = cores()
    runtime_core = available[0]
    pinned = pin(0, runtime_core)
    print(f"rlbam runtime benchmark: python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()}, {len(available)} core(s) available {available}")
    print(f"policy: {args.policy or 'random weights'} ({' -> '.join(str(w.shape[0]) for w in policy.weights)} -> 8)")
    print(f"runtime pinned to core {runtime_core}" if pinned else "runtime NOT pinned (sched_setaffinity unavailable)")
    if hasattr(os, "getloadavg"):
        print("load average before the runs (1, 5, 15 min): " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))

    lat = bench_latency(policy, args.decisions)
    p50, p99, worst, mean = pct(lat)
    print()
    print(f"1. decision latency, one core, {len(lat)} decisions (GazeDecider.decide, perf_counter around it)")
    print(f"   p50 {p50:.4f} ms   p99 {p99:.4f} ms   max {worst:.4f} ms   mean {mean:.4f} ms")
    print(f"   target p99 < {LATENCY_TARGET_MS} ms: {'MET' if p99 < LATENCY_TARGET_MS else 'NOT MET'}"
          f"   p99 / 33.3 ms budget = {p99 / BUDGET_MS:.2%} (budget / p99 = {BUDGET_MS / p99:,.0f}x)")

    if args.previous:
        bench_previous(args.previous, args.decisions, runtime_core)

    set_policy = SetPolicy.load(args.set_policy) if args.set_policy else random_set_policy()
    if set_policy.max_persons < CROWD:
        parser.error(f"--set-policy: {args.set_policy} takes {set_policy.max_persons} persons; this run needs {CROWD}")
    lat = bench_latency(set_policy, args.decisions, crowd_scenes(min(args.decisions, 3000)))
    p50, p99, worst, mean = pct(lat)
    print()
    print(f"1b. set network, {CROWD} persons in every scene ({args.set_policy or 'random weights'}, N = "
          f"{set_policy.max_persons}, {set_policy.max_persons + 2} tokens), one core, {len(lat)} decisions")
    print(f"   p50 {p50:.4f} ms   p99 {p99:.4f} ms   max {worst:.4f} ms   mean {mean:.4f} ms")
    print(f"   target p99 < {SET_LATENCY_TARGET_MS} ms: {'MET' if p99 < SET_LATENCY_TARGET_MS else 'NOT MET'}"
          f"   p99 / 33.3 ms budget = {p99 / BUDGET_MS:.2%} (budget / p99 = {BUDGET_MS / p99:,.0f}x)")
    if args.latency_only:
        return

    busy = None
    busy_core = next((c for c in available if c != runtime_core), None)
    if busy_core is not None:
        busy = subprocess.Popen([sys.executable, "-c", BUSY_LOOP])
        busy_pinned = pin(busy.pid, busy_core)
        load = f"busy-loop process {busy.pid} spinning on core {busy_core}" + ("" if busy_pinned else " (not pinned)")
    else:
        load = "no other core: nothing spinning beside the loop"
    runs = [("default scheduling", None)]
    if not args.no_realtime and hasattr(os, "SCHED_FIFO"):
        runs.append(("SCHED_FIFO priority 10", os.SCHED_FIFO))
    try:
        time.sleep(0.2)
        for label, policy_class in runs:
            if policy_class is not None:
                try:
                    os.sched_setscheduler(0, policy_class, os.sched_param(10))
                except OSError as exc:
                    print(f"\n2b. {label}: not permitted here ({exc}); skipped")
                    break
            stats = bench_loop(policy, args.seconds)
            report_loop(stats, args.seconds, f"{label}, {load}", "2" if policy_class is None else "2b")
        if args.view:
            if len(runs) > 1 and hasattr(os, "SCHED_OTHER"):
                try:
                    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))  # as rlbam run starts
                except OSError:
                    pass
            bench_view(policy, args.seconds, f"default scheduling, {load}")
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()


def report_loop(stats, seconds: float, what: str, number: str) -> None:
    j, lt = stats.jitter_ms, stats.latency_ms
    print()
    print(f"{number}. loop at 30 Hz for {seconds:g} s ({stats.ticks} ticks), {what}")
    print(f"   jitter  p50 {j['p50']:.3f} ms   p99 {j['p99']:.3f} ms   max {j['max']:.3f} ms"
          f"   target p99 < {JITTER_TARGET_MS} ms: {'MET' if j['p99'] < JITTER_TARGET_MS else 'NOT MET'}")
    print(f"   deadline misses {stats.deadline_misses} ({stats.slots_skipped} slots skipped)   decisions {stats.decisions}")
    print(f"   decision latency in the paced loop: p50 {lt['p50']:.4f} ms   p99 {lt['p99']:.4f} ms   max {lt['max']:.4f} ms"
          f"   (p99 / budget = {lt['p99'] / BUDGET_MS:.2%})")


if __name__ == "__main__":
    main()
