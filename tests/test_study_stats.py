"""rlbam.study.stats on synthetic run sets whose truth is known."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as sps

from rlbam.reporting import paper
from rlbam.study import baselines, claims, differences, stats, summary
from run_records import make_record

# --------------------------------------------------------------------------- synthetic runs

# (mean, sd) per configuration, loosely shaped like the paper's Table II; resets as Table III.
PROFILE = {
    ("dql", "eps"): dict(success_rate=(1.0, 0), first_gaze_accuracy=(0.97, 0.01), avg_steps=(2.3, 0.5),
                         confidence=(0.85, 0.05), q_margin=(4.9, 1.0), certainty=(0.70, 0.05),
                         transfer_score=(0.956, 0.02), normalised_reward=(0.95, 0.02), gen=(0.90, 0.03), resets=(0, 0)),
    ("dql", "hab"): dict(success_rate=(1.0, 0), first_gaze_accuracy=(0.97, 0.01), avg_steps=(2.1, 0.5),
                         confidence=(0.88, 0.04), q_margin=(5.0, 1.0), certainty=(0.72, 0.05),
                         transfer_score=(0.963, 0.004), normalised_reward=(0.96, 0.02), gen=(0.90, 0.03), resets=(45, 9)),
    ("vql", "eps"): dict(success_rate=(1.0, 0), first_gaze_accuracy=(0.80, 0.03), avg_steps=(3.7, 0.2),
                         confidence=(0.23, 0.05), q_margin=(0.3, 0.2), certainty=(0.10, 0.03),
                         transfer_score=(0.748, 0.018), normalised_reward=(0.80, 0.03), gen=(0.50, 0.05), resets=(0, 0)),
    ("vql", "hab"): dict(success_rate=(1.0, 0), first_gaze_accuracy=(0.80, 0.03), avg_steps=(3.7, 0.1),
                         confidence=(0.22, 0.03), q_margin=(0.25, 0.2), certainty=(0.10, 0.03),
                         transfer_score=(0.747, 0.008), normalised_reward=(0.80, 0.03), gen=(0.50, 0.05), resets=(93, 7)),
    ("mol", "eps"): dict(success_rate=(0.999, 0.001), first_gaze_accuracy=(0.60, 0.05), avg_steps=(7.8, 1.5),
                         confidence=(0.20, 0.0), q_margin=(0.001, 0.001), certainty=(0.01, 0.005),
                         transfer_score=(0.717, 0.005), normalised_reward=(0.60, 0.05), gen=(0.40, 0.05), resets=(0, 0)),
    ("mol", "hab"): dict(success_rate=(0.95, 0.01), first_gaze_accuracy=(0.50, 0.05), avg_steps=(16.0, 2.0),
                         confidence=(0.20, 0.0), q_margin=(0.0, 0.0), certainty=(0.01, 0.005),
                         transfer_score=(0.65, 0.01), normalised_reward=(0.50, 0.05), gen=(0.40, 0.05), resets=(7368, 28)),
}

BASELINES = {
    "random": {"overall": {"episodes": 1020, "first_gaze_accuracy": 0.124, "success_rate": 0.999, "stuck": 1}},
    "rule-based": {"overall": {"episodes": 1020, "first_gaze_accuracy": 0.93, "success_rate": 0.93, "stuck": 71}},
}


def make_run(method, mode, seed, values, episodes=200):
    """One run record (rlbam.files.run_record, built by run_records) from a dict of metric values."""
    sr = values["success_rate"]
    metrics = {
        "episodes": 1020, "first_gaze_accuracy": values["first_gaze_accuracy"], "success_rate": sr,
        "stuck": int(round((1 - sr) * 1020)), "avg_steps": values["avg_steps"],
        "avg_steps_success": values["avg_steps"], "efficiency": 0.9,
        "avg_return": -1.0, "confidence": values["confidence"], "q_margin": values["q_margin"],
        "certainty": values["certainty"], "normalised_reward": values["normalised_reward"],
        "transfer_score": values["transfer_score"],
    }
    gen = {k: v for k, v in metrics.items() if k not in ("normalised_reward", "transfer_score")}
    gen["first_gaze_accuracy"] = values["gen"]
    resets = int(values["resets"])
    eps = np.maximum(0.01, 0.995 ** np.arange(episodes))
    return make_record(method, mode, seed, metrics=metrics, generalisation=gen,
                    training={"episodes": 10000, "reset_episodes": resets, "reset_episodes_test": resets // 2,
                              "reset_episodes_fresh": resets - resets // 2, "total_resets": resets + resets // 3,
                              "epsilons": eps.tolist(), "steps": [2] * episodes, "success": [True] * episodes,
                              "mean_steps": 2.0},
                    timing={"wall_time_s": 60.0})


def make_study(profile=PROFILE, seeds=9, rng_seed=0, overrides=None, configs=None):
    """Runs drawn from ``profile``; ``overrides[(method, mode)][metric]`` = a list of values per seed."""
    rng = np.random.default_rng(rng_seed)
    overrides = overrides or {}
    runs = []
    for key in configs or profile:
        for s in range(seeds):
            values = {}
            for name, (m, sd) in profile[key].items():
                x = rng.normal(m, sd) if sd else m
                if name in ("success_rate", "first_gaze_accuracy", "confidence", "certainty", "gen",
                            "transfer_score", "normalised_reward"):
                    x = min(1.0, max(0.0, x))
                values[name] = float(max(0.0, x))
            for name, per_seed in overrides.get(key, {}).items():
                values[name] = float(per_seed[s])
            runs.append(make_run(key[0], key[1], s, values))
    return runs


def row(table, method, metric):
    return next(r for r in table["rows"] if r["method"] == method and r["metric"] == metric)


def claim(cl, cid):
    return next(c for c in cl if c["id"] == cid)


# --------------------------------------------------------------------------- basics


def test_metrics_are_ordered_and_named():
    assert list(stats.METRICS)[:3] == ["success_rate", "first_gaze_accuracy", "avg_steps"]
    assert len(stats.METRICS) == 10 and all(isinstance(v, str) and v for v in stats.METRICS.values())
    assert "avg_steps_success" in stats.METRICS and "all episodes" in stats.METRICS["avg_steps"]
    assert stats.METRICS["gen_first_gaze_accuracy"].lower().startswith("generalisation")


def test_ci95_matches_hand_computation():
    x = [0.95, 0.96, 0.97, 0.99, 0.94]
    m, sd, n = np.mean(x), np.std(x, ddof=1), len(x)
    half = sps.t.ppf(0.975, n - 1) * sd / math.sqrt(n)
    lo, hi = stats.ci95(x)
    assert lo == pytest.approx(m - half) and hi == pytest.approx(m + half)
    assert stats.ci95([0.5]) == (None, None)
    assert stats.ci95([0.7, 0.7, 0.7]) == (0.7, 0.7)
    assert stats.ci95([]) == (None, None)


def test_effect_labels():
    assert [stats.effect_label(d) for d in (0.0, 0.19, 0.2, -0.49, 0.5, 0.79, -0.8, 3.0)] == list("NNSSMMLL")
    assert stats.effect_label(None) is None


# --------------------------------------------------------------------------- Table II / III


def test_table_ii_mean_sd_and_paper_beside():
    runs = make_study()
    t2 = stats.table_ii(runs)
    assert [r["label"] for r in t2["rows"]] == ["DQL-EPS", "DQL-HAB", "VQL-EPS", "VQL-HAB", "MOL-EPS", "MOL-HAB"]
    r = next(r for r in t2["rows"] if r["label"] == "MOL-HAB")
    steps = [x.evaluation.metrics["avg_steps"] for x in runs if (x.method, x.mode) == ("mol", "hab")]
    v = r["values"]["avg_steps"]
    assert v["n"] == 9 and v["mean"] == pytest.approx(np.mean(steps)) and v["sd"] == pytest.approx(np.std(steps, ddof=1))
    assert v["paper"] == paper.TABLE_II[("mol", "hab")]["steps"]
    assert r["values"]["certainty"]["paper"] is None  # the paper has no certainty column
    gen = [x.evaluation.generalisation["first_gaze_accuracy"] for x in runs if (x.method, x.mode) == ("mol", "hab")]
    assert r["values"]["gen_first_gaze_accuracy"]["mean"] == pytest.approx(np.mean(gen))
    json.dumps(t2, allow_nan=False)


def test_table_iii_resets_ratio_share_and_paper():
    runs = make_study()
    t3 = stats.table_iii(runs)
    rows = {r["method"]: r for r in t3["rows"]}
    dql = [x.training.reset_episodes for x in runs if (x.method, x.mode) == ("dql", "hab")]
    mol = [x.training.reset_episodes for x in runs if (x.method, x.mode) == ("mol", "hab")]
    assert rows["dql"]["reset_episodes"]["mean"] == pytest.approx(np.mean(dql))
    assert rows["mol"]["ratio_to_dql"] == pytest.approx(np.mean(mol) / np.mean(dql))
    assert rows["mol"]["share"]["mean"] == pytest.approx(np.mean(mol) / 10000)
    assert rows["dql"]["paper"]["mean"] == paper.TABLE_III_RESETS["dql"][0]
    assert rows["mol"]["paper"]["ratio_to_dql"] == pytest.approx(7368.2 / 44.9)
    assert rows["vql"]["reset_episodes_test"]["mean"] + rows["vql"]["reset_episodes_fresh"]["mean"] == pytest.approx(
        rows["vql"]["reset_episodes"]["mean"])


# --------------------------------------------------------------------------- Table IV


def test_paired_t_cohens_d_and_dz_by_hand():
    eps = [4.0, 5.0, 3.0, 6.0]
    hab = [3.5, 4.8, 2.1, 5.0]
    runs = make_study(seeds=4, configs=[("dql", "eps"), ("dql", "hab")],
                      overrides={("dql", "eps"): {"avg_steps": eps}, ("dql", "hab"): {"avg_steps": hab}})
    r = row(stats.table_iv(runs), "dql", "avg_steps")
    diff = [a - b for a, b in zip(eps, hab)]  # EPS - HAB, the paper's orientation
    n = len(diff)
    mean = sum(diff) / n
    sd = math.sqrt(sum((d - mean) ** 2 for d in diff) / (n - 1))
    t = mean / (sd / math.sqrt(n))
    p = 2 * sps.t.sf(abs(t), n - 1)
    s_e, s_h = np.std(eps, ddof=1), np.std(hab, ddof=1)
    d = (np.mean(eps) - np.mean(hab)) / math.sqrt((s_e ** 2 + s_h ** 2) / 2)
    assert r["test"] == "paired t" and r["n_pairs"] == 4 and r["df"] == 3
    assert r["t"] == pytest.approx(t) and r["p"] == pytest.approx(p)
    assert r["mean_diff"] == pytest.approx(mean) and r["sd_diff"] == pytest.approx(sd)
    assert r["d_z"] == pytest.approx(mean / sd)
    assert r["d"] == pytest.approx(d) and r["d_label"] == stats.effect_label(d)
    assert r["paper"] == paper.TABLE_IV[("dql", "avg_steps")]


def test_holm_adjusted_p_is_at_least_raw_and_monotone_within_each_family():
    t4 = stats.table_iv(make_study())
    tested = [r for r in t4["rows"] if r["p"] is not None]
    assert t4["family_size"] == len(tested) > 10
    assert [f["name"] for f in t4["families"]] == ["paper", "added"]
    assert sum(f["size"] for f in t4["families"]) == len(tested)
    for family in t4["families"]:
        members = [r for r in tested if r["family"] == family["name"]]
        assert len(members) == family["size"] > 0
        assert all(r["p_holm"] >= r["p"] - 1e-15 for r in members)
        ordered = sorted(members, key=lambda r: r["p"])
        adj = [r["p_holm"] for r in ordered]
        assert all(a <= b + 1e-15 for a, b in zip(adj, adj[1:]))
        # Holm by hand, within the family: cumulative max of (m - i) p_(i), capped at 1
        m = len(ordered)
        hand = np.minimum(1, np.maximum.accumulate([(m - i) * r["p"] for i, r in enumerate(ordered)]))
        assert adj == pytest.approx(list(hand))
    paper_rows = {(r["method"], r["metric"]) for r in t4["rows"] if r["family"] == "paper"}
    assert paper_rows == set(paper.TABLE_IV)  # the paper's nine rows, and only those
    assert all(r["significant"] == (r["p_holm"] < 0.05) for r in tested)
    assert all(r["p_holm"] is None and not r["significant"] for r in t4["rows"] if r["p"] is None)


def test_a_row_added_to_one_family_leaves_the_other_familys_p_values_alone():
    runs = make_study()

    def holm_of(metrics, family):
        return {(r["method"], r["metric"]): r["p_holm"] for r in stats.table_iv(runs, metrics)["rows"]
                if r["family"] == family and r["p"] is not None}

    paper_metrics = ["success_rate", "avg_steps", "confidence", "transfer_score"]
    before = holm_of(paper_metrics, "paper")
    after = holm_of(paper_metrics + ["q_margin", "certainty", "first_gaze_accuracy"], "paper")  # ours added
    assert before and after == before
    ours = holm_of(["q_margin", "certainty"], "added")
    assert holm_of(["q_margin", "certainty", "transfer_score"], "added") == ours  # the paper's transfer rows added
    # under one family for everything (the old correction) adding our rows did move the paper's
    assert holm_of(paper_metrics + ["q_margin", "certainty", "first_gaze_accuracy"], "added") != {}


def test_seeds_for_power_decreases_as_effect_grows():
    ns = [stats.seeds_for_power(d)[0] for d in (0.2, 0.35, 0.5, 0.8, 1.2, 2.0)]
    assert all(isinstance(n, int) for n in ns)
    assert ns == sorted(ns, reverse=True) and ns[0] > ns[-1]
    assert stats.seeds_for_power(0.35)[0] == 67  # solve_power gives 66.02
    assert stats.seeds_for_power(-0.35)[0] == 67  # two-sided: the sign does not matter
    assert stats.seeds_for_power(0.0) == (None, "d_z = 0: no number of seeds suffices")
    assert stats.seeds_for_power(None)[0] is None
    assert stats.seeds_for_power(25.0)[0] in (2, 3)  # the solver fails there; the fallback answers


def test_power_reported_for_non_significant_dql_rows():
    t4 = stats.table_iv(make_study())
    for r in t4["rows"]:
        if r["method"] == "dql" and r["p"] is not None and not r["significant"] and r["d_z"]:
            assert isinstance(r["seeds_for_80_power"], int) and r["seeds_for_80_power"] >= 2
        if r["significant"]:
            assert r["seeds_for_80_power"] is None


def test_all_differences_zero_says_no_variance():
    runs = make_study()
    r = row(stats.table_iv(runs), "dql", "success_rate")  # 1.0 in every run of both modes
    assert r["t"] is None and r["p"] is None and r["p_holm"] is None and r["d_z"] is None
    assert "no variance" in r["note"] and r["mean_diff"] == 0.0
    assert r["seeds_for_80_power"] is None


def test_same_values_in_both_modes_but_varying_gives_d_zero():
    vals = [0.2, 0.3, 0.25, 0.4, 0.35]
    runs = make_study(seeds=5, configs=[("vql", "eps"), ("vql", "hab")],
                      overrides={("vql", "eps"): {"confidence": vals}, ("vql", "hab"): {"confidence": vals}})
    r = row(stats.table_iv(runs), "vql", "confidence")
    assert r["t"] is None and "no variance" in r["note"] and r["d"] == pytest.approx(0.0) and r["d_label"] == "N"


def test_constant_nonzero_difference_uses_sign_test():
    eps = [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
    hab = [x - 1.0 for x in eps]
    runs = make_study(seeds=8, configs=[("dql", "eps"), ("dql", "hab")],
                      overrides={("dql", "eps"): {"avg_steps": eps}, ("dql", "hab"): {"avg_steps": hab}})
    r = row(stats.table_iv(runs), "dql", "avg_steps")
    assert r["test"] == "sign test" and r["t"] is None
    assert r["p"] == pytest.approx(2 * 0.5 ** 8) and "sign test" in r["note"]


def test_one_seed_and_missing_method_do_not_crash():
    one = make_study(seeds=1)
    t2 = stats.table_ii(one)
    assert all(r["note"] == "one run: SD undefined" for r in t2["rows"])
    assert all(v["sd"] is None for r in t2["rows"] for v in r["values"].values())
    t4 = stats.table_iv(one)
    assert all(r["p"] is None and "one pair" in r["note"] for r in t4["rows"])
    assert t4["family_size"] == 0

    no_mol = make_study(configs=[k for k in PROFILE if k[0] != "mol"])
    t4 = stats.table_iv(no_mol)
    assert all(r["note"] == "no runs of this method" for r in t4["rows"] if r["method"] == "mol")
    t5 = stats.table_v(no_mol)
    e = t5["rows"][0]["modes"]["eps"]
    assert e["F"] is not None or e["note"]  # two methods remain
    assert "no data: MOL" in (t5["rows"][2]["modes"]["hab"]["note"] or "")
    cl = claims.claims(no_mol, BASELINES)
    assert claim(cl, 5)["verdict"] == claims.NOT_TESTABLE
    assert claim(cl, 7)["verdict"] == claims.NOT_TESTABLE and "not testable" in claim(cl, 7)["evidence"]
    assert claim(cl, 2)["verdict"] in (claims.HOLDS, claims.NOT_SIGNIFICANT, claims.FAILS)

    only_eps = make_study(configs=[("dql", "eps")])
    r = row(stats.table_iv(only_eps), "dql", "avg_steps")
    assert r["p"] is None and "no HAB runs" in r["note"]
    assert claim(claims.claims(only_eps), 1)["verdict"] == claims.NOT_TESTABLE

    for runs in (one, no_mol, only_eps, []):
        json.dumps(summary.summary(runs, BASELINES), allow_nan=False)
        json.dumps(summary.summary(runs, None), allow_nan=False)


def test_all_equal_values_everywhere():
    flat = {k: {m: (v[0], 0.0) for m, v in prof.items()} for k, prof in PROFILE.items()}
    for k in flat:
        flat[k] = dict(flat[k], avg_steps=(3.0, 0.0), transfer_score=(0.8, 0.0))
    runs = make_study(profile=flat)
    t5 = stats.table_v(runs)
    steps = next(r for r in t5["rows"] if r["metric"] == "avg_steps")
    assert steps["modes"]["eps"]["F"] is None and "no variance" in steps["modes"]["eps"]["note"]
    success = next(r for r in t5["rows"] if r["metric"] == "success_rate")
    e = success["modes"]["hab"]  # methods differ, no variance within: Kruskal-Wallis
    assert e["F"] is None and e["test"] == "Kruskal-Wallis" and e["p"] is not None
    cl = claims.claims(runs, BASELINES)
    assert claim(cl, 11)["verdict"] == claims.NOT_SIGNIFICANT and "no variance" in claim(cl, 11)["evidence"]
    assert claim(cl, 2)["verdict"] == claims.NOT_SIGNIFICANT
    json.dumps(summary.summary(runs, BASELINES), allow_nan=False)


# --------------------------------------------------------------------------- Table V


def test_anova_against_hand_example():
    groups = {"dql": [1.0, 2.0, 3.0], "vql": [2.0, 3.0, 4.0], "mol": [5.0, 6.0, 7.0]}
    allv = [x for g in groups.values() for x in g]
    grand = sum(allv) / len(allv)
    ssb = sum(len(g) * (sum(g) / len(g) - grand) ** 2 for g in groups.values())
    ssw = sum((x - sum(g) / len(g)) ** 2 for g in groups.values() for x in g)
    f = (ssb / 2) / (ssw / 6)
    res = stats.anova(groups)
    assert res["F"] == pytest.approx(f) and res["F"] == pytest.approx(13.0)
    assert res["p"] == pytest.approx(sps.f.sf(f, 2, 6))
    assert (res["df_between"], res["df_within"]) == (2, 6)
    # the same through table_v on runs
    over = {(m, mode): {"q_margin": vals} for m, vals in groups.items() for mode in ("eps", "hab")}
    runs = make_study(seeds=3, overrides=over)
    r = next(r for r in stats.table_v(runs)["rows"] if r["metric"] == "q_margin")
    assert r["modes"]["eps"]["F"] == pytest.approx(f) and r["modes"]["hab"]["F"] == pytest.approx(f)
    assert r["modes"]["eps"]["paper"] == paper.TABLE_V["q_margin"]["eps"]


def test_anova_degenerate_groups():
    assert "fewer than two methods" in stats.anova({"dql": [1.0, 2.0], "vql": []})["note"]
    assert stats.anova({"dql": [1.0], "vql": [2.0]})["F"] is None


# --------------------------------------------------------------------------- claims


def _steps_study(hab_steps):
    eps = [2.4, 2.6, 2.2, 2.5, 2.3, 2.7, 2.4, 2.5, 2.6]
    return make_study(overrides={("dql", "eps"): {"avg_steps": eps}, ("dql", "hab"): {"avg_steps": hab_steps(eps)}})


def test_claim_fewer_steps_holds_with_a_large_effect():
    cl = claims.claims(_steps_study(lambda eps: [x - 1.0 + 0.05 * ((i % 3) - 1) for i, x in enumerate(eps)]), BASELINES)
    c = claim(cl, 2)
    assert c["verdict"] == claims.HOLDS
    assert c["numbers"]["table_iv"]["p_holm"] < 0.05 and c["numbers"]["table_iv"]["mean_diff"] > 0


def test_claim_fewer_steps_not_significant_for_identical_distributions():
    cl = claims.claims(_steps_study(lambda eps: eps[::-1]), BASELINES)  # same values, shuffled over seeds
    c = claim(cl, 2)
    assert c["verdict"] == claims.NOT_SIGNIFICANT
    assert c["numbers"]["table_iv"]["mean_diff"] == pytest.approx(0.0, abs=1e-12)


def test_claim_fewer_steps_does_not_hold_when_reversed():
    cl = claims.claims(_steps_study(lambda eps: [x + 1.0 + 0.05 * ((i % 3) - 1) for i, x in enumerate(eps)]), BASELINES)
    assert claim(cl, 2)["verdict"] == claims.FAILS


def test_claims_on_a_paper_like_study():
    cl = claims.claims(make_study(), BASELINES)
    assert [c["id"] for c in cl] == list(range(1, 13))
    v = {c["id"]: c["verdict"] for c in cl}
    assert v[1] == claims.HOLDS  # DQL 1.0 everywhere
    assert v[5] == claims.HOLDS  # MOL-HAB success 0.95 vs 0.999, steps 16 vs 7.8, transfer 0.65 vs 0.717
    assert v[7] == claims.HOLDS  # 45 < 93 << 7368
    assert v[8] == claims.FAILS  # VQL and MOL first-gaze accuracy below the rule-based 0.93
    assert v[9] == claims.HOLDS and v[10] == claims.HOLDS
    assert v[11] == claims.HOLDS  # transfer SD 0.004 vs 0.02
    for c in cl:
        assert c["verdict"] in claims.VERDICTS
        assert c["evidence"] and c["rule"] and c["parts"]
    c7 = claim(cl, 7)
    assert c7["numbers"]["paper_means"]["mol"] == paper.TABLE_III_RESETS["mol"][0]
    assert c7["numbers"]["ratio_mol_vql"] > 10


def test_threshold_claims_fail_when_the_threshold_fails():
    success = [1.0] * 8 + [0.99]
    resets = {"mol": [200, 210, 190, 205, 195, 200, 202, 198, 201]}  # only ~2x VQL's 93
    runs = make_study(overrides={("dql", "hab"): {"success_rate": success}, ("mol", "hab"): {"resets": resets["mol"]}})
    cl = claims.claims(runs, BASELINES)
    c1 = claim(cl, 1)
    assert c1["verdict"] == claims.FAILS and c1["numbers"]["hab"]["failed_episodes"] == 10
    c7 = claim(cl, 7)
    assert c7["verdict"] == claims.FAILS
    assert [p["verdict"] for p in c7["parts"]] == [claims.HOLDS, claims.HOLDS, claims.FAILS]


def test_far_above_needs_a_large_effect():
    # DQL's confidence significantly above the tabular methods' (60 seeds) but by d ~ 0.5 only
    prof = {k: dict(v) for k, v in PROFILE.items()}
    for k in prof:
        prof[k]["confidence"] = (0.50, 0.10) if k[0] == "dql" else (0.45, 0.10)
    c = claim(claims.claims(make_study(profile=prof, seeds=60, rng_seed=4), BASELINES), 10)
    assert c["verdict"] == claims.FAILS
    # significant after Holm over the claim's 8 tests: fails on d; the rest are not significant there
    assert all("not far above" in p["evidence"] for p in c["parts"])
    assert all(p["verdict"] == (claims.FAILS if p["p_claim"] < 0.05 else claims.NOT_SIGNIFICANT) for p in c["parts"])
    assert any(p["verdict"] == claims.FAILS for p in c["parts"])
    assert claim(claims.claims(make_study(), BASELINES), 10)["verdict"] == claims.HOLDS


def test_null_claim_on_vql():
    eps = [3.6, 3.8, 3.7, 3.9, 3.5, 3.7, 3.8, 3.6, 3.7]
    over = {("vql", "eps"): {"avg_steps": eps, "confidence": [0.2 + 0.01 * i for i in range(9)],
                             "transfer_score": [0.74 + 0.002 * i for i in range(9)]},
            ("vql", "hab"): {"avg_steps": eps[::-1], "confidence": [0.2 + 0.01 * i for i in range(9)][::-1],
                             "transfer_score": [0.74 + 0.002 * i for i in range(9)][::-1]}}
    # equal means (d = 0, the old |d| < 0.2 rule said "holds"), but the seeds' differences spread
    # wider than the margins: equivalence is not shown, the claim is inconclusive
    c = claim(claims.claims(make_study(overrides=over), BASELINES), 6)
    assert c["verdict"] == claims.INCONCLUSIVE
    assert all(r["d"] == pytest.approx(0, abs=1e-9) for r in c["numbers"]["table_iv"])
    tight = {k: [x + 0.02 * m * (-1) ** i for i, x in enumerate(v)]
             for (k, v), m in zip(over[("vql", "eps")].items(), (0.23, 0.03, 0.007))}
    over[("vql", "hab")] = tight
    assert claim(claims.claims(make_study(overrides=over), BASELINES), 6)["verdict"] == claims.HOLDS
    over[("vql", "hab")] = dict(tight, avg_steps=[x + 2.0 + 0.03 * ((i % 3) - 1) for i, x in enumerate(eps)])
    assert claim(claims.claims(make_study(overrides=over), BASELINES), 6)["verdict"] == claims.FAILS


def test_baselines_absent_or_in_evaluation_shape():
    runs = make_study()
    assert claim(claims.claims(runs, None), 8)["verdict"] == claims.NOT_TESTABLE
    wrapped = {"policies": BASELINES, "paper": {}}
    assert claim(claims.claims(runs, wrapped), 8)["verdict"] == claim(claims.claims(runs, BASELINES), 8)["verdict"]
    bt = baselines.baselines_table(BASELINES)
    assert [r["paper"] for r in bt["rows"]] == [paper.RANDOM_ACCURACY, paper.RULE_BASED_ACCURACY]
    assert bt["rows"][1]["first_gaze_accuracy"] == 0.93
    assert baselines.baselines_table(None)["rows"][0]["note"] == "no baseline results"


def test_differences_flag_large_departures_as_findings():
    runs = make_study(overrides={("mol", "hab"): {"avg_steps": [3.0, 3.1, 2.9, 3.0, 3.2, 2.8, 3.0, 3.1, 2.9]}})
    diffs = differences.differences(runs, BASELINES)
    hit = [d for d in diffs if d["what"].startswith("MOL-HAB avg steps on the paper's count")]
    assert hit and "lower than the paper reports" in hit[0]["text"] and "16.14" in hit[0]["text"]
    assert set(hit[0]["rules"]) == {"2 SD", "10 %"}


def test_paper_quoted_tables_are_complete():
    assert len(paper.TABLE_IV) == 9
    assert {m for m, _ in paper.TABLE_IV} == {"dql", "vql", "mol"}
    assert set(paper.TABLE_V) == {"success_rate", "avg_steps", "confidence", "q_margin", "transfer_score"}


def test_training_values_are_read_from_the_record_fields():
    record = make_record("dql", "hab", 0, metrics={"first_gaze_accuracy": 0.9},
                         training={"reset_episodes": 7, "reset_episodes_fresh": 3, "epsilons": [1.0, 0.5]})
    assert stats.training_value(record, "reset_episodes") == record.training.reset_episodes == 7
    assert stats.training_value(record, "reset_episodes_fresh") == record.training.reset_episodes_fresh == 3
    assert stats.training_series(record, "epsilons") == record.training.epsilons == [1.0, 0.5]
    assert stats.metric_value(record, "first_gaze_accuracy") == record.evaluation.metrics["first_gaze_accuracy"]
    assert stats.training_value(make_record("dql", "hab", 0, training={"final_epsilon": None}), "final_epsilon") is None
    assert stats.training_value(record, "no_such_field") is None
    assert stats.training_series(record, "thresholds") == []  # tau fixed: no series


def test_runs_scored_before_steps_counted_failures_are_read_in_todays_sense():
    def scored(**metrics):
        return make_record("dql", "eps", 0, metrics=metrics)

    old = scored(success_rate=0.9, avg_steps=1.0)  # success-only, as rlbam wrote it before
    assert stats.metric_value(old, "avg_steps_success") == 1.0
    assert stats.metric_value(old, "avg_steps") == pytest.approx(0.9 * 1.0 + 0.1 * 50)
    assert stats.metric_value(scored(success_rate=0.0, avg_steps=None), "avg_steps") == 50.0
    new = scored(success_rate=0.9, avg_steps=5.9, avg_steps_success=1.0)
    assert stats.metric_value(new, "avg_steps") == 5.9 and stats.metric_value(new, "avg_steps_success") == 1.0
