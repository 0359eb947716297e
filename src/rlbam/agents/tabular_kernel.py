"""A tabular run (VQL or MOL on a noise-free gaze env) trained whole in compiled code (docs/design.md#tabular-lockstep).

An episode of a tabular run lasts about four steps, so the Python around it (the env's reset
draws, the exploration schedule, the per-episode records) cost more than the learning did, even
with the runs in lockstep. :func:`train_run` runs one run's episodes, steps and episode
boundaries alike, compiled by numba (no fast-math: each operation is rounded as numpy and
Python round it), from arrays the caller fills once per run (:mod:`rlbam.learning.tabular_fast`):

- **Draws**: numpy's PCG64 (:func:`next_raw`: the 128-bit LCG step and the XSL-RR output, on
  64-bit halves) and its two draws, ``random()`` (``(u >> 11) * 2**-53``) and ``integers(n)``
  (Lemire's multiply-shift on ``next_uint32``, the 32-bit half kept as numpy keeps it, with
  numpy's rejection; no draw for ``n == 1``). A generator is six uint64s (:data:`GEN_FIELDS`),
  read from and written back to the numpy generator's ``state``, so it ends where drawing alone
  leaves it (tested against ``random_raw``, ``random`` and ``integers``).
- **The env**: the reset's draws (``mix_fraction``'s ``random()`` when both pools hold trials,
  ``integers(len(pool))``, ``integers(8)`` for the initial gaze) from the env's generator; each
  step's scalar reward and MOL's six objectives by ``GazeEnv.step``'s operations, rounded to
  float32 as the env rounds them. MOL's gaze-alignment ``cos`` comes precomputed per trial (by
  ``math.cos``, as the env takes it).
- **The learner**: a table row per visited (scene, gaze) in a float64 array, row 0 the
  read-only ``init_q`` row for unseen states, ``slots[scene, gaze]`` the row of each; new rows
  log their (scene, gaze) in the order the learner alone creates its keys. Acting and MOL's
  greedy next action: the first maximum, or on a tie of n actions the ``integers(n)``-th tied one
  (the learner's own generator, drawn only on a tie); MOL scalarises with elementwise products
  summed in objective order.
- **Exploration**: EPS, HAB (corrected or ``literal``) and AHAB as
  :mod:`rlbam.learning.exploration` computes them (:func:`after_step`, :func:`end_episode`;
  tested step by step). AHAB's tau is the ``k``-th smallest of its full window (numpy's
  percentile ``method="higher"`` on a window of fixed size picks a fixed rank) looked up in a
  table of ``adaptive_threshold`` per length, so the kernel does no rounding of its own.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: The fields of a generator array: the 128-bit state and increment as (high, low) halves,
#: then numpy's buffered 32-bit half (``has_uint32``, ``uinteger``).
GEN_FIELDS = ("state_hi", "state_lo", "inc_hi", "inc_lo", "has_uint32", "uinteger")
#: The exploration state: floats (epsilon, eps_prev) and ints (tau, resets this episode,
#: window fill, window head, steps this episode); the settings: floats (minimum, decay) and
#: ints (mode 0/1/2 = eps/hab/ahab, literal, window, percentile rank k).
EXPLORATION_FLOATS = ("epsilon", "eps_prev")
EXPLORATION_INTS = ("tau", "resets", "filled", "head", "steps")
MODE_CODES = {"eps": 0, "hab": 1, "ahab": 2}
#: What :func:`train_run` reports in ``out``.
OUT_FIELDS = ("begun", "ended", "total_steps", "rows_used", "in_episode")

_MASK32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_S11 = np.uint64(11)
_S58 = np.uint64(58)
_ONE = np.uint64(1)
_MULT_HI = np.uint64(2549297995355413924)  # PCG64's 128-bit multiplier, high and low halves
_MULT_LO = np.uint64(4865540595714422341)
_DOUBLE = 1.0 / 9007199254740992.0  # 2**-53
_N_ACTIONS = 8
_N_OBJECTIVES = 6


def pack_generator(rng: np.random.Generator) -> np.ndarray:
    """The PCG64 generator ``rng`` as the six uint64s of :data:`GEN_FIELDS`."""
    state = rng.bit_generator.state
    if state.get("bit_generator") != "PCG64":
        raise TypeError(f"rng: a PCG64 generator only (got {state.get('bit_generator')})")
    s, inc = int(state["state"]["state"]), int(state["state"]["inc"])
    low = (1 << 64) - 1
    return np.array([s >> 64, s & low, inc >> 64, inc & low, int(state["has_uint32"]), int(state["uinteger"])],
                    dtype=np.uint64)


def unpack_generator(gen: np.ndarray, rng: np.random.Generator) -> None:
    """Set ``rng``'s state to the generator array ``gen`` (:func:`pack_generator`'s inverse)."""
    g = [int(x) for x in gen.tolist()]
    rng.bit_generator.state = {"bit_generator": "PCG64", "state": {"state": (g[0] << 64) | g[1], "inc": (g[2] << 64) | g[3]},
                               "has_uint32": g[4], "uinteger": g[5]}


@njit(cache=True, error_model="numpy")
def _mulhi(a: np.uint64, b: np.uint64) -> np.uint64:
    """The high 64 bits of the 128-bit product a * b."""
    a_lo, a_hi = a & _MASK32, a >> _S32
    b_lo, b_hi = b & _MASK32, b >> _S32
    p0, p1, p2, p3 = a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi
    mid = (p0 >> _S32) + (p1 & _MASK32) + (p2 & _MASK32)
    return p3 + (p1 >> _S32) + (p2 >> _S32) + (mid >> _S32)


@njit(cache=True, error_model="numpy")
def next_raw(gen: np.ndarray) -> np.uint64:
    """PCG64's next 64-bit output (``random_raw``): state <- state * mult + inc, then XSL-RR."""
    s_hi, s_lo = gen[0], gen[1]
    lo = s_lo * _MULT_LO
    hi = _mulhi(s_lo, _MULT_LO) + s_hi * _MULT_LO + s_lo * _MULT_HI
    new_lo = lo + gen[3]
    hi = hi + gen[2] + (_ONE if new_lo < lo else np.uint64(0))
    gen[0], gen[1] = hi, new_lo
    x = hi ^ new_lo
    rot = hi >> _S58
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


@njit(cache=True, error_model="numpy")
def _uint32(gen: np.ndarray) -> np.uint64:
    if gen[4] != 0:
        gen[4] = 0
        return gen[5]
    raw = next_raw(gen)
    gen[4], gen[5] = _ONE, raw >> _S32
    return raw & _MASK32


@njit(cache=True, error_model="numpy")
def random(gen: np.ndarray) -> float:
    """``Generator.random()``."""
    return float(next_raw(gen) >> _S11) * _DOUBLE


@njit(cache=True, error_model="numpy")
def integers(gen: np.ndarray, n: int | np.int64) -> np.int64:
    """``Generator.integers(n)`` for ``1 <= n < 2**32``."""
    if n == 1:
        return np.int64(0)  # numpy draws nothing for a single value
    excl = np.uint64(n)
    m = _uint32(gen) * excl
    leftover = m & _MASK32
    if leftover < excl:
        threshold = (_MASK32 - (excl - _ONE)) % excl
        while leftover < threshold:
            m = _uint32(gen) * excl
            leftover = m & _MASK32
    return np.int64(m >> _S32)


@njit(cache=True, error_model="numpy")
def begin_episode(xi: np.ndarray) -> None:
    """``Exploration.begin_episode``: no steps and no resets yet (the caller records epsilon and tau)."""
    xi[1] = 0
    xi[4] = 0


@njit(cache=True, error_model="numpy")
def after_step(xf: np.ndarray, xi: np.ndarray, pi: np.ndarray, steps: int, goal: bool) -> None:
    """``Exploration.after_step``: dishabituation on a step past tau without the goal."""
    xi[4] = steps
    if steps > xi[0] and not goal and pi[0] != 0:
        if pi[1] != 0 or xi[1] == 0:  # literal: every step past tau; corrected: the first of an episode
            xf[1] = xf[0]
            xf[0] = 1.0
            xi[1] += 1


@njit(cache=True, error_model="numpy")
def _habituate(pf: np.ndarray, epsilon: float) -> float:
    value = epsilon * pf[1]
    return value if value > pf[0] else pf[0]  # max(minimum, epsilon * decay), Python's max


@njit(cache=True, error_model="numpy")
def end_episode(xf: np.ndarray, xi: np.ndarray, pf: np.ndarray, pi: np.ndarray, lengths: np.ndarray,
                tau_table: np.ndarray, goal: bool) -> int:
    """``Exploration.end_episode``: epsilon for the next episode (habituation, spontaneous
    recovery) and AHAB's window; returns the episode's resets (the caller begins the next)."""
    resets = xi[1]
    reset = resets > 0
    if pi[0] == 0:
        xf[0] = _habituate(pf, xf[0])
    elif goal and reset:
        xf[0] = xf[1]  # spontaneous recovery
    elif reset and pi[1] == 0:
        xf[0] = _habituate(pf, xf[1])  # a failed dishabituated episode continues from eps_prev
    else:
        xf[0] = _habituate(pf, xf[0])
    if pi[0] == 2 and goal and not reset:
        window = pi[2]
        lengths[xi[3]] = xi[4]
        xi[3] = (xi[3] + 1) % window
        if xi[2] < window:
            xi[2] += 1
        if xi[2] == window:
            xi[0] = tau_table[kth_smallest(lengths, pi[3])]
    return resets


@njit(cache=True, error_model="numpy")
def kth_smallest(lengths: np.ndarray, k: int) -> int:
    """``np.sort(lengths)[k]`` of non-negative episode lengths, by counting each length: the same
    integer, without numba's compiled sort (over a second of the kernel's first compile)."""
    top = 0
    for n in lengths:
        if n > top:
            top = n
    counts = np.zeros(top + 1, dtype=np.int64)
    for n in lengths:
        counts[n] += 1
    seen = 0
    for n in range(top + 1):
        seen += counts[n]
        if seen > k:
            return n
    return top


@njit(cache=True, error_model="numpy")
def _greedy(q: np.ndarray, row: int, weights: np.ndarray, vector: bool, gen: np.ndarray, values: np.ndarray) -> int:
    """The greedy action of table row ``row`` (``values``: scratch for its scalar Q)."""
    for a in range(_N_ACTIONS):
        if vector:
            s = q[row, a, 0] * weights[0]
            for i in range(1, _N_OBJECTIVES):
                s += q[row, a, i] * weights[i]
            values[a] = s
        else:
            values[a] = q[row, a, 0]
    best = 0
    for a in range(1, _N_ACTIONS):
        if values[a] > values[best]:
            best = a
    n = np.int64(0)  # not a literal 0 (integers' one specialisation is for an int64 n)
    for a in range(_N_ACTIONS):
        if values[a] == values[best]:
            n += 1
    if n > 1:
        pick = integers(gen, n)
        for a in range(_N_ACTIONS):
            if values[a] == values[best]:
                if pick == 0:
                    return a
                pick -= 1
    return best


@njit(cache=True, error_model="numpy")
def train_run(agent_gen, env_gen, episodes, max_steps, first_trial, first_gaze,
              goal, ea, prox, azimuth, social, align, scene_of, n_test, n_sim, mix_fraction,
              t_max, ea_scale, penalty, p_max, f_max, vector,
              q, slots, order, alpha, gamma, weights,
              xf, xi, pf, pi, lengths, tau_table,
              rec_epsilon, rec_tau, rec_trial, rec_steps, rec_success, rec_resets, rec_return, out):  # type: ignore[no-untyped-def]
    """Train one run from its first episode (its trial and gaze drawn by the env's seeded reset)
    until ``episodes`` episodes ended or ``max_steps`` steps were taken; see the module docstring.
    The records of episode i go to ``rec_*[i]`` (``rec_epsilon``, ``rec_tau``, ``rec_trial`` per
    episode begun, the others per episode ended); ``out`` gets :data:`OUT_FIELDS`."""
    used = out[3]
    begun = 0
    ended_count = 0
    total = 0
    trial = first_trial
    gaze = first_gaze
    r = np.empty(_N_OBJECTIVES)
    target = np.empty(_N_OBJECTIVES)
    values = np.empty(_N_ACTIONS)
    n_actions = np.int64(_N_ACTIONS)  # an int64, not the literal 8: integers compiles once, for every n
    while True:
        rec_epsilon[begun] = xf[0]  # begin_episode
        rec_tau[begun] = xi[0]
        rec_trial[begun] = trial
        begin_episode(xi)
        begun += 1
        sc = scene_of[trial]
        g = goal[trial]
        steps = 0
        ret = 0.0
        stop = False
        while True:
            here = slots[sc, gaze]
            if random(agent_gen) < xf[0]:
                a = integers(agent_gen, n_actions)
            else:
                a = _greedy(q, here, weights, vector, agent_gen, values)
            success = a == g
            scalar = 0.0 if success else (ea[trial, a] - ea[trial, g]) / ea_scale - penalty
            steps += 1
            total += 1
            truncated = not success and steps >= t_max
            if here == 0:  # the state's first update: its row, at init_q
                here = used
                for b in range(q.shape[1]):  # q[used] = q[0], as a loop: a slice assignment compiles
                    for i in range(q.shape[2]):  # numba's shape-mismatch message (its string code), ~2 s
                        q[used, b, i] = q[0, b, i]
                slots[sc, gaze] = used
                order[used] = sc * _N_ACTIONS + gaze
                used += 1
            nxt = slots[sc, a]
            if vector:
                r[0] = np.float32(0.0 if success else -1.0)
                r[1] = np.float32(-min(abs(prox[trial, a] - prox[trial, g]) / p_max, 1.0))
                r[2] = np.float32(align[trial, a])
                s_a = social[trial, a]
                r[3] = np.float32(-1.0 if np.isnan(s_a) else -min(abs(s_a - social[trial, g]) / f_max, 1.0))
                r[4] = np.float32(-abs((azimuth[trial, a] - azimuth[trial, gaze] + 180.0) % 360.0 - 180.0) / 180.0)
                r[5] = np.float32(0.0 if a == gaze else -1.0)
                if success:
                    for i in range(_N_OBJECTIVES):
                        target[i] = r[i]
                else:
                    a_star = _greedy(q, nxt, weights, vector, agent_gen, values)
                    for i in range(_N_OBJECTIVES):
                        target[i] = r[i] + gamma * q[nxt, a_star, i]
                for i in range(_N_OBJECTIVES):
                    current = q[here, a, i]
                    q[here, a, i] = current + alpha * (target[i] - current)
            else:
                value = scalar
                if not success:
                    best = q[nxt, 0, 0]
                    for b in range(1, _N_ACTIONS):
                        if q[nxt, b, 0] > best:
                            best = q[nxt, b, 0]
                    value = scalar + gamma * best
                current = q[here, a, 0]
                q[here, a, 0] = current + alpha * (value - current)
            ret += scalar
            gaze = a
            after_step(xf, xi, pi, steps, success)
            ended = success or truncated
            if ended:
                rec_resets[ended_count] = end_episode(xf, xi, pf, pi, lengths, tau_table, success)
                rec_steps[ended_count] = steps
                rec_success[ended_count] = success
                rec_return[ended_count] = ret
                ended_count += 1
            if ended_count >= episodes or total >= max_steps:
                stop = True
                out[4] = 0 if ended else 1
                break
            if ended:
                break
        if stop:
            break
        # the next reset's draws, from the env's generator (GazeEnv.draw_between, then the gaze)
        if n_test > 0 and n_sim > 0:
            first = random(env_gen) < mix_fraction
        else:
            first = n_test > 0
        trial = integers(env_gen, n_test) if first else n_test + integers(env_gen, n_sim)
        gaze = integers(env_gen, n_actions)
    out[0], out[1], out[2], out[3] = begun, ended_count, total, used


__all__ = ["EXPLORATION_FLOATS", "EXPLORATION_INTS", "GEN_FIELDS", "MODE_CODES", "OUT_FIELDS", "after_step", "begin_episode",
           "end_episode", "integers", "kth_smallest", "next_raw", "pack_generator", "random", "train_run", "unpack_generator"]
