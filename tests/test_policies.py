"""`jaxnav.rl.policies`: a policy's report name, its file rebuilding its settings, and the scenarios
a bare name means for it."""
import json

import jax
import pytest

import jaxnav
from jaxnav.rl import agents, policies


def test_a_policy_is_named_by_its_algorithm_and_the_settings_that_are_not_the_defaults():
    assert policies.policy_name({"algorithm": "td3", "hp": {}}) == "td3"
    assert policies.policy_name({"algorithm": "td3"}) == "td3"
    assert policies.policy_name({"algorithm": "tao_td3", "hp": {"history": 1}}) == "tao_td3 history=1"
    assert policies.policy_name({"algorithm": "tao_td3", "hp": {"history": 20, "head_sizes": [400, 300]}}) == "tao_td3"
    named = policies.policy_name({"algorithm": "sac", "hp": {"feature_sizes": [16, 16], "backbone": "separate"}})
    assert named == "sac backbone=separate,feature_sizes=16-16"
    assert policies.algorithm_of(named) == "sac"
    # every recorded setting counts: a file whose window was a default of its day, not of today's
    assert policies.policy_name({"algorithm": "tao_td3", "hp": {}, "hparams": {"algorithm": "tao_td3", "history": 8}}) \
        == "tao_td3 history=8"


def test_a_policy_file_rebuilds_its_settings_even_after_a_default_changes(tmp_path):
    hp = agents.HParams(algorithm="tao_td3", feature_sizes=(8,), lstm_size=4, head_sizes=(8,))
    given = {"feature_sizes": (8,), "lstm_size": 4, "head_sizes": (8,)}
    params = policies.policy_params(agents.init(jax.random.PRNGKey(0), hp).params, hp)
    stacked = jax.tree.map(lambda x: x[None], params)
    policies.save_policies(str(tmp_path / "p"), stacked, given, "tao_td3")
    meta_path = tmp_path / "p" / "policy.json"
    meta = json.loads(meta_path.read_text())
    assert meta["hp"] == {"feature_sizes": [8], "lstm_size": 4, "head_sizes": [8]}
    assert meta["hparams"]["history"] == 20 and meta["hparams"]["algorithm"] == "tao_td3"
    assert policies.load_policies(str(tmp_path / "p"))[0] == hp
    # The window length written as the default of the day it was exported (8): loaded as 8, not
    # as today's 20, which the LSTM would accept without a word.
    meta["hparams"]["history"] = 8
    meta_path.write_text(json.dumps(meta))
    assert policies.load_policies(str(tmp_path / "p"))[0].history == 8
    # A file from before `hparams` was recorded: today's defaults with the settings given.
    meta_path.write_text(json.dumps({k: v for k, v in meta.items() if k != "hparams"}))
    assert policies.load_policies(str(tmp_path / "p"))[0] == hp
    meta["hparams"]["dropout"] = 0.1
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="dropout"):
        policies.load_policies(str(tmp_path / "p"))


def test_bare_scenario_names_mean_the_policys_own_world():
    v0, v1 = {"env": "training"}, {"env": "training-v1", "world": "v1"}
    assert policies.policy_world(v0) == "v0" and policies.policy_world({}) == "v0"
    assert policies.policy_world(v1) == "v1"
    assert policies.scenarios_for(["training"], v0) == ["training-v0"]
    assert policies.scenarios_for(["training", "static3-v0"], v1) == ["training-v1", "static3-v0"]
    assert policies.scenarios_for(["all"], v1) == jaxnav.scenario_names("v1")
    assert policies.scenarios_for(["all-v0", "static1-v0"], v1) == jaxnav.scenario_names("v0")
    with pytest.raises(ValueError, match="unknown scenario"):
        policies.scenarios_for(["all-v7"], v1)
