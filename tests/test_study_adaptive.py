"""rlbam.study.adaptive (AHAB and the tau sweep in the study) on synthetic runs whose truth is known,
the grid's ahab mode and tau sweep, and the report section."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rlbam.study import adaptive, claims, report, stats
from rlbam.study.grid import StudyConfig, build_config, load_toml
from run_records import make_record, spec_for

SEEDS = 9
# per (method, mode, tau): metric means; every run adds the same per-seed noise (so pairs are paired)
BASE = dict(success_rate=0.99, first_gaze_accuracy=0.6, avg_steps=3.0, confidence=0.5, q_margin=1.0, certainty=0.3,
            transfer_score=0.8, normalised_reward=0.6, gen=0.5, resets=0.0, train_steps=4.0, train_success=1.0)


def make_run(method, mode, seed, values, tau=10, variant="", steps=None):
    rng = np.random.default_rng(1000 + seed)
    noise = {k: float(rng.normal(0, 0.01 * max(1.0, abs(v)))) for k, v in values.items()}
    v = {k: values[k] + noise[k] for k in values}
    metrics = {k: v[k] for k in stats.METRICS if k in v}
    metrics["episodes"] = 1020
    own = np.random.default_rng([seed, len(mode), tau])  # resets vary independently per configuration
    resets = max(0, int(round(values["resets"] + 5 * own.normal()))) if values["resets"] else 0
    steps = steps or [seed, 2, 3]
    spec = spec_for(method, mode, seed, variant=variant,
                    config={"train": {"exploration": {"mode": mode, "tau": tau}}})
    return make_record(method, mode, seed, spec=spec, metrics=metrics, generalisation={"first_gaze_accuracy": v["gen"]},
                    training={"episodes": 10000, "reset_episodes": resets, "mean_steps": v["train_steps"],
                              "success_rate": min(1.0, v["train_success"]), "steps": steps,
                              "success": [True] * len(steps), "epsilons": [1.0, 0.995, 0.99][:len(steps)],
                              "thresholds": [10, 12, 15 + seed] if mode == "ahab" else None})


def study(profile, sweep=None):
    """{(method, mode): overrides of BASE}; ``sweep``: {tau: overrides} of MOL-HAB runs."""
    runs = []
    for (method, mode), over in profile.items():
        runs += [make_run(method, mode, s, {**BASE, **over}) for s in range(SEEDS)]
    for tau, over in (sweep or {}).items():
        runs += [make_run("mol", "hab", s, {**BASE, **over}, tau=tau, variant=f"tau{tau}") for s in range(SEEDS)]
    return runs


MOL_HARMED = {("mol", "eps"): {}, ("mol", "hab"): dict(success_rate=0.90, avg_steps=6.0, train_steps=9.0, resets=7000)}
DQL_HELPED = {("dql", "eps"): dict(avg_steps=2.3), ("dql", "hab"): dict(avg_steps=2.0, confidence=0.6, resets=45)}


def question(summary, qid):
    return next(q for q in summary["questions"] if q["id"] == qid)


# --------------------------------------------------------------------------- verdicts


def test_ahab_that_restores_mol_rescues_it():
    runs = study({**MOL_HARMED, ("mol", "ahab"): dict(resets=50)})
    s = adaptive.summary(runs)
    q = question(s, "A1")
    assert q["verdict"] == claims.HOLDS
    assert set(q["numbers"]["harmed_by_hab"]) == {"Success rate", stats.METRICS["avg_steps"], "Training episode length"}
    assert q["numbers"]["resets_removed"] == pytest.approx(1 - 50 / 7000, abs=0.01)
    better = [p for p in q["parts"] if " > " in p["part"] or " < " in p["part"]]
    assert len(better) == 4 and all(p["verdict"] == claims.HOLDS for p in better)  # resets + 3 harmed metrics


def test_ahab_that_keeps_resetting_mol_does_not_rescue_it():
    runs = study({**MOL_HARMED, ("mol", "ahab"): dict(success_rate=0.90, avg_steps=6.0, train_steps=9.0, resets=7000)})
    q = question(adaptive.summary(runs), "A1")
    assert q["verdict"] == claims.FAILS  # significantly worse than MOL-EPS on success, steps
    failed = {p["part"] for p in q["parts"] if p["verdict"] == claims.FAILS}
    assert "MOL-AHAB not significantly worse than MOL-EPS on Success rate" in failed


def test_nothing_to_rescue_is_said_when_hab_does_mol_no_harm():
    runs = study({("mol", "eps"): {}, ("mol", "hab"): dict(resets=700), ("mol", "ahab"): dict(resets=60)})
    q = question(adaptive.summary(runs), "A1")
    assert q["numbers"]["harmed_by_hab"] == [] and "nothing there to rescue" in q["context"]
    assert q["verdict"] == claims.HOLDS  # fewer resets, and no worse than either


def test_ahab_keeps_what_hab_gives_dql_or_not():
    keeps = adaptive.summary(study({**DQL_HELPED, ("dql", "ahab"): dict(avg_steps=2.0, confidence=0.6, resets=40)}))
    q = question(keeps, "A2")
    assert q["verdict"] == claims.HOLDS
    assert set(q["numbers"]["gains_of_hab"]) == {stats.METRICS["avg_steps"], "Softmax confidence"}
    assert q["numbers"]["tau"]["final"]["mean"] == pytest.approx(15 + 4)  # 15 + seed, seeds 0-8
    loses = adaptive.summary(study({**DQL_HELPED, ("dql", "ahab"): dict(avg_steps=2.3)}))
    assert question(loses, "A2")["verdict"] == claims.FAILS


def test_the_tau_sweep_answers_per_tau_in_its_own_family():
    runs = study({**MOL_HARMED, ("mol", "ahab"): dict(resets=50)},
                 sweep={30: dict(resets=20), 50: dict(success_rate=0.90, avg_steps=6.0, train_steps=9.0, resets=7000)})
    s = adaptive.summary(runs)
    assert question(s, "T30")["verdict"] == claims.HOLDS
    assert question(s, "T50")["verdict"] == claims.FAILS
    sweep_rows = s["sweep_tests"]["rows"]
    assert {r["candidate"] for r in sweep_rows} == {"MOL-HAB (tau 30)", "MOL-HAB (tau 50)"}
    assert {r["reference"] for r in sweep_rows} == {"MOL-EPS", "MOL-HAB (tau 10)"}
    assert {r["candidate"] for r in s["ahab_tests"]["rows"]} == {"MOL-AHAB"}
    # the two families are corrected separately
    assert s["sweep_tests"]["family_size"] == sum(r["p"] is not None for r in sweep_rows)
    labels = [r["label"] for r in s["configurations"]]
    assert labels == ["MOL-EPS", "MOL-HAB (tau 10)", "MOL-HAB (tau 30)", "MOL-HAB (tau 50)", "MOL-AHAB"]


def test_orientation_is_reference_minus_candidate():
    runs = study({**MOL_HARMED, ("mol", "ahab"): dict(resets=50)})
    row = next(r for r in adaptive.summary(runs)["ahab_tests"]["rows"]
               if r["reference"] == "MOL-HAB (tau 10)" and r["metric"] == "reset_episodes")
    assert row["mean_ref"] > row["mean_cand"] and row["mean_diff"] > 0 and row["t"] > 0 and row["significant"]
    assert not [r for r in adaptive.summary(runs)["ahab_tests"]["rows"]
                if r["reference"] == "MOL-EPS" and r["metric"] == "reset_episodes"]  # EPS never resets


def test_a_threshold_that_never_fires_is_recognised_as_eps():
    runs = [make_run("mol", "eps", s, BASE, steps=[3, 4, s]) for s in range(3)]
    runs += [make_run("mol", "hab", s, {**BASE, "resets": 700}) for s in range(3)]
    runs += [make_run("mol", "hab", s, BASE, tau=50, variant="tau50", steps=[3, 4, s]) for s in range(3)]
    q = question(adaptive.summary(runs), "T50")
    assert q["numbers"]["trained_as_eps"] is True and "never fires" in q["context"]
    runs[-1].training.steps = [3, 5, 2]
    assert question(adaptive.summary(runs), "T50")["numbers"]["trained_as_eps"] is False


def test_no_ahab_and_no_sweep_gives_no_section():
    assert adaptive.summary(study(MOL_HARMED)) is None


def test_missing_configurations_are_not_testable():
    s = adaptive.summary(study({("mol", "ahab"): dict(resets=50)}))
    assert question(s, "A1")["verdict"] == claims.NOT_TESTABLE


# --------------------------------------------------------------------------- the grid


def test_grid_with_ahab_and_the_tau_sweep():
    config = build_config("paper", modes=("eps", "hab", "ahab"), tau_sweep=(10, 30, 50))
    specs = config.specs()
    assert len(specs) == 81 + 2 * 9
    sweep = [s for s in specs if s.variant]
    assert {s.variant for s in sweep} == {"tau30", "tau50"} and {s.method for s in sweep} == {"mol"}
    assert {s.mode for s in sweep} == {"hab"}
    assert sweep[0].name == "mol-hab-tau30-s0-held-out"
    assert {s.config["train"]["exploration"]["tau"] for s in sweep} == {30, 50}
    assert len({s.filename for s in specs}) == len(specs)
    # the grid's EPS and HAB runs keep the hashes they have without AHAB or the sweep
    paper = {s.filename for s in build_config("paper").specs()}
    assert paper <= {s.filename for s in specs}
    ahab = next(s for s in specs if s.mode == "ahab")
    assert ahab.config["train"]["exploration"]["window"] == 100


def test_sweep_tau_of_the_grid_is_trained_only_without_hab():
    assert StudyConfig(modes=("eps", "hab"), tau_sweep=(10, 30)).sweep_taus() == (30,)
    assert StudyConfig(modes=("eps", "ahab"), tau_sweep=(10, 30)).sweep_taus() == (10, 30)
    assert StudyConfig(tau_sweep=(10, 30), exploration={"tau": 30}).sweep_taus() == (10,)
    assert not [s for s in StudyConfig(methods=("dql",), tau_sweep=(30,)).specs() if s.variant]


@pytest.mark.parametrize("kwargs, field", [
    ({"tau_sweep": (30, 30)}, "tau_sweep"), ({"tau_sweep": (-1,)}, "tau_sweep"), ({"tau_sweep": ("30",)}, "tau_sweep"),
    ({"sweep_methods": ("sac",)}, "sweep_methods"), ({"modes": ("eps", "greedy")}, "modes"),
])
def test_grid_validation_names_the_setting(kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field}:"):
        StudyConfig(**kwargs)


def test_toml_sets_the_sweep(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text('[study]\nmodes = ["eps", "hab", "ahab"]\ntau_sweep = [10, 30, 50]\n[exploration]\nwindow = 50\n')
    config = build_config("quick", path)
    assert config.modes == ("eps", "hab", "ahab") and config.sweep_taus() == (30, 50)
    assert next(s for s in config.specs() if s.mode == "ahab").config["train"]["exploration"]["window"] == 50
    assert load_toml(path)["tau_sweep"] == [10, 30, 50]


def test_store_records_the_variant(tmp_path):
    from rlbam.files.run_store import RunStore

    spec = next(s for s in StudyConfig(tau_sweep=(30,), seeds=(0,)).specs() if s.variant)
    store = RunStore(tmp_path)
    store.write(spec, make_record("mol", "hab", 0, spec=spec))
    assert store.read(spec).variant == "tau30"
    assert json.loads(store.path(spec).read_text())["variant"] == "tau30"


# --------------------------------------------------------------------------- the report


def test_report_section_keeps_sweep_runs_out_of_the_papers_tables(tmp_path):
    runs = study({**MOL_HARMED, ("mol", "ahab"): dict(resets=50)}, sweep={30: dict(resets=20)})
    report.write_report(tmp_path, runs, None, {"protocol": ["held-out"]})
    data = json.loads((tmp_path / "statistics.json").read_text())
    rows = {r["label"]: r["n"] for r in data["table_ii"]["rows"]}
    assert rows["MOL-HAB"] == SEEDS and rows["MOL-AHAB"] == SEEDS  # the sweep's MOL-HAB runs are not in it
    assert data["adaptive"]["sweep_runs"] == SEEDS
    assert {q["id"] for q in data["adaptive"]["questions"]} == {"A1", "T30"}
    md = (tmp_path / "report.md").read_text()
    assert "## 10. Adaptive habituation and MOL's threshold" in md
    section = md.split("## 10. Adaptive habituation")[1]
    header = next(line for line in section.splitlines() if line.startswith("| Configuration | n | tau"))
    cols = [c.strip() for c in header.strip("|").split("|")]
    assert cols[cols.index("random policy") - 1] == adaptive.KEYS["success_rate"]  # chance beside the test success
    assert "(A1) Adaptive tau rescues MOL: holds." in md and "(T30) A fixed tau of 30 rescues MOL: holds." in md
    assert (tmp_path / "figures" / "fig_adaptive_tau.png").stat().st_size > 1000
    assert (tmp_path / "figures" / "fig_adaptive_resets.png").stat().st_size > 1000
    # the paper's Table IV stays HAB vs EPS only
    assert {r["method"] for r in data["table_iv"]["rows"]} >= {"mol"}
    assert "AHAB" not in json.dumps(data["table_iv"])


@pytest.mark.parametrize("args, message", [
    (["--tau", "10,thirty"], "--tau: expected comma-separated integers"),
    (["--tau", "30,30"], "--tau (tau_sweep): must be distinct integers"),
    (["--modes", "eps,ahab,greedy"], "--modes (modes): must be a non-empty list of eps, hab, ahab"),
])
def test_cli_study_errors_name_the_option(tmp_path, args, message):
    from typer.testing import CliRunner

    from rlbam.cli import app

    result = CliRunner().invoke(app, ["study", "--scale", "quick", "--out", str(tmp_path), *args])
    assert result.exit_code != 0 and message in result.output
    assert "Traceback" not in result.output and not list(tmp_path.iterdir())
