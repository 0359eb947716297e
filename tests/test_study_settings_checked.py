"""Every study setting is checked before any work starts (issue 18): the TOML file and the flags,
key by key against the dataclasses' fields and types, with one line naming the key, the value
and what is allowed; seeds are integers only, and a range is checked before it is expanded."""

from __future__ import annotations

import dataclasses

import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.study.grid import StudyConfig, build_config, sections
from rlbam.study.settings_check import check_study_config, check_study_data

runner = CliRunner()


@pytest.mark.parametrize("toml, says", [
    ("[study]\nseeds = 5\n", "[study] seeds: must be a list of integers (got 5)"),
    ("[study]\nmethods = 5\n", "[study] methods: must be a list of strings (got 5)"),
    ("[study]\nprotocol = 3\n", "[study] protocol: must be a list of strings (got 3)"),
    ("[study]\nseeds = [true, false]\n", "[study] seeds: must be a list of integers (got [True, False])"),
    ("[study]\nseeds = [0.9, 1.5]\n", "[study] seeds: must be a list of integers (got [0.9, 1.5])"),
    ('[study]\nseeds = ["012"]\n', "[study] seeds: must be a list of integers (got ['012'])"),
    ("[study]\nepisode = 3\n", "[study] episode: unknown study setting; did you mean 'episodes'?"),
    ("[dql]\nnope = 3\n", "[dql] nope: unknown setting"),
    ("[dql]\nbach_size = 3\n", "[dql] bach_size: unknown setting; did you mean 'batch_size'?"),
    ("[env]\nbogus = 1\n", "[env] bogus: unknown setting"),
    ("[dql]\nbatch_size = 0\n", "[dql] batch_size: must be an integer >= 1 (got 0)"),
    ("[dql]\nlearning_rate = true\n", "[dql] learning_rate: must be a number (got True)"),
    ("[env]\nmix_fraction = 2\n", "[env] mix_fraction: must be a number in [0, 1] (got 2)"),
    ("[exploration]\ntau = -3\n", "[exploration] tau: must be an integer >= 0 (got -3)"),
    ("[env]\nsim_frames = 100000000\n", "[env] sim_frames: must be an integer 1..1,000,000 (got 100000000)"),
    ("[dql]\nbuffer_size = 1000000000000\n", "[dql] buffer_size: 1,000,000,000,000 transitions reserve"),
])
def test_a_bad_setting_is_one_line_before_any_work(tmp_path, toml, says):
    path = tmp_path / "study.toml"
    path.write_text(toml)
    out = tmp_path / "study"
    result = runner.invoke(app, ["study", "--scale", "quick", "--config", str(path), "--out", str(out), "--no-report"])
    assert result.exit_code == 2, result.output
    assert says in result.output
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1
    assert not out.exists()  # nothing was started


@pytest.mark.parametrize("seeds, says", [
    ("1000000", "a seed must be an integer 0..999,999 (got 1000000"),
    ("0-99999999999", "a seed must be an integer 0..999,999 (got 99999999999"),
    ("0-5000", "at most 1000 seeds"),
    ("\u0663", "is not a seed or a range of them"),  # an Arabic-Indic three
    ("012", "is not a seed or a range of them"),
    ("5-2", "runs backwards"),
    ("1,x", "'x' is not a seed"),
])
def test_seeds_on_the_command_line_are_ascii_integers_checked_before_expansion(tmp_path, seeds, says):
    result = runner.invoke(app, ["study", "--scale", "quick", "--seeds", seeds, "--out", str(tmp_path / "s")])
    assert result.exit_code == 2 and says in result.output, result.output


@pytest.mark.parametrize("args, says", [
    (["--methods", "foo"], "--methods (methods): must be a non-empty list of dql, vql, mol (got ['foo'])"),
    (["--scale", "huge"], "--scale (scale): must be one of paper, quick (got 'huge')"),
    (["--episodes", "0"], "--episodes (episodes): must be an integer >= 1 (got 0)"),
    (["--config", "{toml}"], "--config {toml}: methods: must be a non-empty list of dql, vql, mol (got ['foo'])"),
    (["--config", "{toml}", "--methods", "bar"], "--methods (methods): must be a non-empty list"),  # the flag wins
    (["--config", "{toml}", "--seeds", "0-x"], "error: --seeds: expected e.g. 0-8"),  # the flag's own error
])
def test_a_bad_study_setting_names_the_flag_or_the_file_it_came_from(tmp_path, args, says):
    toml = tmp_path / "study.toml"
    toml.write_text('[study]\nmethods = ["foo"]\n')
    args = [a.format(toml=toml) for a in args]
    result = runner.invoke(app, ["study", *(["--scale", "quick"] if "--scale" not in args else []), *args,
                                 "--out", str(tmp_path / "s"), "--no-report"], env={"COLUMNS": "250"})
    assert result.exit_code == 2 and says.format(toml=toml) in result.output, result.output


def test_the_check_reads_the_dataclasses_so_a_new_field_is_covered():
    @dataclasses.dataclass
    class Grown(StudyConfig):  # a field a later change adds (e.g. a training-scene setting)
        crowd_size: int = 6

    with pytest.raises(ValueError, match=r"\[study\] crowd_size: must be an integer \(got 'six'\)"):
        check_study_data({"crowd_size": "six"}, Grown, sections())
    assert check_study_data({"crowd_size": 8}, Grown, sections()) == {"crowd_size": 8}


def test_good_settings_pass_and_the_memory_bound_scales_with_the_machine():
    config = build_config("quick", None, seeds=(0,))
    assert config.seeds == (0,)
    assert build_config("quick", None, protocol="seen").protocol == ("seen",)  # one string: a one-item list
    with pytest.raises(ValueError, match=r"\[dql\] buffer_size: 10,000 transitions reserve .* this machine has 0.0 GiB"):
        check_study_config(config, memory=1000)
