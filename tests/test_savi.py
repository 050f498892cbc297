"""SAVi: f_λ in torch, the descriptor as the decoder's query, no RL gradient into f_D, the ablations, the stages.

Networks are the cpu widths on random inputs; the training runs use one train episode, two envs and 16-step
rollouts (``small_config``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from savibench_agents.gan import GanAgent
from savibench_agents.savi import CATEGORY_WEIGHTS, SaviAgent
from savibench_agents.smt import SMTAgent
from test_smt import random_inputs
from test_train import small_config

from savibench.agents import check_label_keys
from savibench.errors import SavibenchError
from savibench.goal_estimate import GoalEstimate
from savibench.leaderboard import entry_label
from savibench.train.checkpoint import load_checkpoint, save_checkpoint
from savibench.train.descriptor_policy import (
    ABLATIONS,
    NUM_CATEGORIES,
    PREDICTED_LOGITS,
    PREDICTED_OFFSET,
    SOUNDING,
    GoalDescriptorRecurrentPolicy,
    aggregate_goals,
    empty_goal_state,
)
from savibench.train.ppo import ppo_losses
from savibench.train.stages import STAGE_ONE_DIR, shared_stage_one, stage_one_result, stage_runs
from savibench.train.supervised import load_supervised_checkpoint
from savibench.train.trainer import Trainer


def savi(ablation: str | None = None, memory_size: int = 8, seed: int = 0, **options):
    torch.manual_seed(seed)
    return SaviAgent.build_policy("cpu", memory_size=memory_size, ablation=ablation, **options).eval()


def observations(steps: int, envs: int, silent_from: int = 3, seed: int = 0) -> dict:
    """Random observations whose target falls silent (all-zero spectrogram) from step ``silent_from`` on."""
    generator = torch.Generator().manual_seed(seed)
    spectrogram = torch.rand(steps, envs, 65, 26, 2, generator=generator) * 0.05
    spectrogram[silent_from:] = 0.0
    headings = torch.randint(-1, 3, (steps, envs, 1), generator=generator) * torch.pi / 2
    pose = torch.cat([torch.randn(steps, envs, 2, generator=generator) * 3, headings,
                      torch.arange(steps).float()[:, None, None].expand(steps, envs, 1)], dim=-1)
    return {"rgb": torch.randint(0, 255, (steps, envs, 64, 64, 3), dtype=torch.uint8, generator=generator),
            "depth": torch.rand(steps, envs, 64, 64, 1, generator=generator), "spectrogram": spectrogram,
            "pose": pose, "prev_action": torch.randint(0, 5, (steps, envs), generator=generator),
            "goal_vector": torch.randn(steps, envs, 3, generator=generator) * 4,
            "category": torch.randint(0, NUM_CATEGORIES, (steps, envs), generator=generator)}


def episode_masks(steps: int, envs: int) -> torch.Tensor:
    masks = torch.ones(steps, envs)
    masks[0] = 0
    masks[4, 1] = 0  # env 1 starts a new episode at step 4
    return masks


def decoder_queries(policy, inputs, masks) -> tuple[torch.Tensor, object]:
    """The queries the decoder got (rows, 1, d), sorted back into (T, N) order by the rows they answered."""
    seen = []
    handle = policy.transformer.decoder.register_forward_hook(lambda module, args, output: seen.append(args[0]))
    output = policy(inputs, policy.initial_state(masks.shape[1]), masks)
    handle.remove()
    return torch.cat(seen), output


# --- f_λ ------------------------------------------------------------------------------------------------------
def test_torch_aggregation_equals_the_numpy_goal_estimate_through_sound_silence_and_new_episodes():
    rng = np.random.default_rng(0)
    steps, envs = 12, 3
    poses = np.concatenate([rng.normal(size=(steps, envs, 2)) * 3,
                            rng.integers(-2, 2, (steps, envs, 1)) * np.pi / 2,
                            np.arange(steps)[:, None, None].repeat(envs, 1)], axis=-1)
    sounding = rng.random((steps, envs)) < 0.6
    offsets, logits = rng.normal(size=(steps, envs, 2)) * 4, rng.normal(size=(steps, envs, 21))
    masks = np.ones((steps, envs))
    masks[0], masks[5, 1] = 0, 0
    estimate, locations, categories = GoalEstimate(envs), [], []
    for t in range(steps):
        for env in np.nonzero(masks[t] == 0)[0]:
            estimate.reset(env)
        estimate.update(list(range(envs)), poses[t], sounding[t], offsets[t], logits[t])
        locations.append(estimate.locations(list(range(envs)), poses[t]))
        categories.append(estimate.categories(list(range(envs))))
    as_tensor = lambda array: torch.as_tensor(array, dtype=torch.float32)  # noqa: E731
    located, aggregated, state = aggregate_goals(empty_goal_state(envs), as_tensor(poses), torch.as_tensor(sounding),
                                                 as_tensor(offsets), as_tensor(logits), as_tensor(masks))
    np.testing.assert_allclose(located.numpy(), np.array(locations), atol=1e-4)
    np.testing.assert_allclose(aggregated.numpy(), np.array(categories), atol=1e-5)
    # Carried state: the second half of the sequence continues from the first half's state.
    _, _, half = aggregate_goals(empty_goal_state(envs), as_tensor(poses[:6]), torch.as_tensor(sounding[:6]),
                                 as_tensor(offsets[:6]), as_tensor(logits[:6]), as_tensor(masks[:6]))
    rest, _, _ = aggregate_goals(half, as_tensor(poses[6:]), torch.as_tensor(sounding[6:]), as_tensor(offsets[6:]),
                                 as_tensor(logits[6:]), as_tensor(masks[6:]))
    np.testing.assert_allclose(rest.numpy(), np.array(locations[6:]), atol=1e-4)


# --- the query ------------------------------------------------------------------------------------------------
def test_savi_queries_the_decoder_with_the_descriptor_and_smt_with_the_current_embedding():
    policy = savi()
    inputs = policy.prepare(observations(6, 2))
    masks = episode_masks(6, 2)
    queries, output = decoder_queries(policy, inputs, masks)
    descriptor = output.aux["goal_descriptor"]  # (T, N, 23)
    assert queries.shape[-1] == 64 and (queries[..., 23:] == 0).all()  # D_t zero-padded, no projection
    assert sorted(map(tuple, queries[:, 0, :23].tolist())) == sorted(map(tuple, descriptor.flatten(0, 1).tolist()))
    torch.manual_seed(0)
    smt = SMTAgent.build_policy("cpu", memory_size=8).eval()
    inputs = random_inputs(smt, 6, 2)
    queries, output = decoder_queries(smt, inputs, masks)
    current = smt.fuse(smt._project(smt.elements(inputs))[:, :, None], inputs["pose"])[:, :, 0]  # (T, N, d)
    assert sorted(map(tuple, queries[:, 0].round(decimals=4).tolist())) == \
        sorted(map(tuple, current.flatten(0, 1).round(decimals=4).tolist()))


def test_the_descriptor_reads_the_predictions_while_sounding_and_carries_them_through_silence():
    policy = savi()
    raw = observations(6, 2, silent_from=3)
    inputs = policy.prepare(raw)
    assert inputs[SOUNDING][:3].all() and not inputs[SOUNDING][3:].any()
    levels = inputs["audio_levels"][:3].flatten(0, 1)
    predicted = policy.descriptor.location.from_levels(levels)
    torch.testing.assert_close(inputs[PREDICTED_OFFSET][:3].flatten(0, 1), predicted)
    output = policy(inputs, policy.initial_state(2), torch.ones(6, 2))
    categories = output.aux["goal_descriptor"][..., :NUM_CATEGORIES]
    torch.testing.assert_close(categories[0], inputs[PREDICTED_LOGITS][0])  # the first sound as it is
    torch.testing.assert_close(categories[1], 0.5 * categories[0] + 0.5 * inputs[PREDICTED_LOGITS][1])
    torch.testing.assert_close(categories[5], categories[2])  # silent: kept


def test_frozen_encoders_store_the_element_and_give_the_same_policy_output():
    policy = savi()
    raw, masks = observations(5, 2), episode_masks(5, 2)
    expected = policy(policy.prepare(raw), policy.initial_state(2), masks)
    for name in SaviAgent.stage_two_freeze:
        policy.parts()[name].requires_grad_(False)
    prepared = policy.prepare(raw)
    assert "element" in prepared and "rgb" not in prepared and "depth" not in prepared
    output = policy(prepared, policy.initial_state(2), masks)
    torch.testing.assert_close(output.logits, expected.logits)
    torch.testing.assert_close(output.values, expected.values)


def test_reading_the_memory_in_length_groups_equals_attending_over_every_slot():
    torch.manual_seed(0)
    policy = SMTAgent.build_policy("cpu", memory_size=20).eval()
    inputs = random_inputs(policy, 16, 8)
    masks = torch.ones(16, 8)
    masks[0], masks[5, 1], masks[9, 3], masks[12, 6] = 0, 0, 0, 0
    state = policy.initial_state(8)
    everything = policy.read_memory  # the reference: one group over all M slots, padding masked
    from savibench.train.memory import joined_memory, memory_windows

    projected = {"memory": policy._project(state["memory"]), "valid": state["valid"]}
    elements = policy._project(policy.elements(inputs))
    windows, valid, _ = memory_windows(projected, elements, masks)
    fused = policy.fuse(windows, inputs["pose"]).flatten(0, 1)
    padding = ~valid.flatten(0, 1)
    encoded = policy.transformer.encoder(fused, src_key_padding_mask=padding)
    reference = policy.transformer.decoder(fused[:, -1:], encoded, memory_key_padding_mask=padding)[:, 0]
    joined = joined_memory(projected["memory"], elements)
    grouped = everything(joined, valid.sum(-1), inputs["pose"], None).flatten(0, 1)
    assert len(valid.sum(-1).unique()) > 8  # windows of many lengths, in several groups
    torch.testing.assert_close(grouped, reference, atol=1e-5, rtol=1e-5)


def test_the_memory_holds_exactly_the_last_150_steps_of_the_episode():
    policy = savi(memory_size=150)
    raw = observations(160, 1)
    inputs, masks = policy.prepare(raw), torch.ones(160, 1)
    masks[0] = 0
    output = policy(inputs, policy.initial_state(1), masks)
    assert int(output.state["valid"].sum()) == 150
    torch.testing.assert_close(output.state["memory"][0, 0, -4:], inputs["pose"][10, 0])  # oldest kept: step 10

    def last_value(step: int) -> torch.Tensor:
        changed = {key: value.clone() for key, value in inputs.items()}
        changed["rgb"][step] = 1.0 - changed["rgb"][step]
        return policy(changed, policy.initial_state(1), masks).values[-1]

    torch.testing.assert_close(last_value(9), output.values[-1])  # 151 steps back: forgotten
    assert not torch.allclose(last_value(10), output.values[-1])  # 150 steps back: remembered


# --- no RL gradient into f_D ------------------------------------------------------------------------------------
def test_ppo_gives_the_descriptor_no_gradient_and_its_own_objective_trains_the_location_predictor_only(tmp_path):
    # Fails if the descriptor were computed with gradient in the forward pass (PPO's loss would reach f_D^L) or if
    # the objective trained anything beside the location predictor.
    trainer = Trainer(small_config("savi", updates=1, memory_size=1), tmp_path / "run")
    trainer.start_envs()
    trainer.collect_rollout()
    (batch,) = trainer.storage.minibatches(1, np.random.default_rng(0))
    policy = trainer.policy
    policy.zero_grad(set_to_none=True)
    ppo_losses(policy, batch, trainer.config.ppo)["loss"].backward()
    assert all(p.grad is None for p in policy.descriptor.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.actor.parameters())
    assert not any(p.requires_grad for p in policy.descriptor.category.parameters())  # pretrained, frozen
    descriptor_ids = {id(p) for p in policy.descriptor.parameters()}
    assert not descriptor_ids & {id(p) for group in trainer.ppo.optimizer.param_groups for p in group["params"]}
    (objective,) = trainer.ppo.objectives
    assert {id(p) for p in objective.parameters} == {id(p) for p in policy.descriptor.location.parameters()}
    assert (objective.epochs, objective.num_minibatches, objective.lr) == (5, 1, 1e-3)
    before = {name: p.detach().clone() for name, p in policy.named_parameters()}
    trainer.ppo.update(trainer.storage, np.random.default_rng(0))
    trainer.collector.close()
    changed = {name for name, p in policy.named_parameters() if not torch.equal(p, before[name])}
    assert any(name.startswith("descriptor.location.") for name in changed)
    assert not any(name.startswith("descriptor.category.") for name in changed)


# --- ablations --------------------------------------------------------------------------------------------------
def test_each_ablation_changes_what_it_names_and_nothing_else():
    raw, masks = observations(6, 2), episode_masks(6, 2)
    full = savi()
    full_inputs = full.prepare(raw)
    reference = full(full_inputs, full.initial_state(2), masks).aux["goal_descriptor"]
    categories, locations = reference[..., :NUM_CATEGORIES], reference[..., NUM_CATEGORIES:]
    weights = full.state_dict()
    sounding = full_inputs[SOUNDING][..., None]

    def descriptor_of(ablation: str) -> tuple[torch.Tensor, object]:
        policy = savi(ablation)
        return policy(policy.prepare(raw), policy.initial_state(2), masks).aux["goal_descriptor"], policy

    for name in ("c-only", "l-only", "no-aggregation", "random-category"):
        descriptor, policy = descriptor_of(name)
        assert policy.state_dict().keys() == weights.keys()
        assert all(torch.equal(value, weights[key]) for key, value in policy.state_dict().items()), name
        c, loc = descriptor[..., :NUM_CATEGORIES], descriptor[..., NUM_CATEGORIES:]
        if name == "c-only":
            torch.testing.assert_close(c, categories)
            assert (loc == 0).all()
        elif name == "l-only":
            torch.testing.assert_close(loc, locations)
            assert (c == 0).all()
        elif name == "no-aggregation":  # this step's prediction while sounding, the no-sound values while silent
            torch.testing.assert_close(c, torch.where(sounding, full_inputs[PREDICTED_LOGITS], 1 / NUM_CATEGORIES))
            assert not torch.allclose(c, categories)
            assert (loc[~sounding[..., 0]] == 10.0).all()
        else:  # the injected prior moves C only
            torch.testing.assert_close(loc, locations)
            assert not torch.allclose(c, categories)
    descriptor, oracle = descriptor_of("oracle-descriptor")
    one_hot = torch.nn.functional.one_hot(raw["category"], NUM_CATEGORIES).float()
    torch.testing.assert_close(descriptor, torch.cat([one_hot, raw["goal_vector"][..., :2]], dim=-1))
    assert not oracle.descriptor.predicts_category and oracle.rollout_objectives() == []
    assert SaviAgent.with_ablation("oracle-descriptor").privileged_keys == ("goal_vector", "category")
    assert SaviAgent.with_ablation("oracle-descriptor").label_keys == ()
    acting = SaviAgent(policy=oracle)  # the agent eval makes from its checkpoint: reads the facts, trains on none
    assert acting.privileged_keys == ("goal_vector", "category") and check_label_keys(acting) == ()
    assert all(torch.equal(oracle.state_dict()[key], value) for key, value in weights.items())
    off_policy = savi("off-policy")
    gan = load_supervised_checkpoint(GanAgent.default_checkpoint)["module"]
    assert all(torch.equal(off_policy.descriptor.location.state_dict()[key], value.float())
               for key, value in gan.items())
    assert off_policy.rollout_objectives() == [] and not any(
        p.requires_grad for p in off_policy.descriptor.location.parameters())
    others = {key: value for key, value in weights.items() if not key.startswith("descriptor.location.")}
    assert all(torch.equal(off_policy.state_dict()[key], value) for key, value in others.items())
    gru = savi("gru")
    assert isinstance(gru, GoalDescriptorRecurrentPolicy)
    assert gru.state_encoder.gru.input_size == gru.encoder.output_size + NUM_CATEGORIES + 2
    assert set(ABLATIONS) == {"c-only", "l-only", "no-aggregation", "gru", "oracle-descriptor", "random-category",
                              "off-policy"}


def test_an_unknown_ablation_lists_the_valid_ones_in_one_line(tmp_path):
    with pytest.raises(SavibenchError) as error:
        Trainer(small_config("savi", ablation="c_only"), tmp_path / "run")
    message = str(error.value)
    assert "\n" not in message and all(name in message for name in ABLATIONS) and "'c-only'" in message
    with pytest.raises(SavibenchError, match="has no ablations"):
        Trainer(small_config("chen", ablation="c-only"), tmp_path / "chen")
    # An ablation is its own leaderboard entry, beside the full model's.
    assert entry_label({"agent": "savi", "variant": "c-only", "perfect_stopping": False}) == "savi/c-only"
    assert entry_label({"agent": "savi", "perfect_stopping": False}) == "savi"


# --- bad input ----------------------------------------------------------------------------------------------------
def test_a_category_checkpoint_of_another_module_preset_or_path_is_refused_in_one_line(tmp_path):
    with pytest.raises(SavibenchError, match="trains module 'location', not category"):
        savi(category_checkpoint=GanAgent.default_checkpoint)
    payload = load_supervised_checkpoint(CATEGORY_WEIGHTS)
    save_checkpoint(tmp_path / "paper.pt", {**payload, "preset": "paper"})
    with pytest.raises(SavibenchError, match="has preset 'paper' widths") as error:
        savi(category_checkpoint=str(tmp_path / "paper.pt"))
    assert "\n" not in str(error.value)
    with pytest.raises(SavibenchError):
        savi(category_checkpoint=str(tmp_path / "missing.pt"))


# --- stages ---------------------------------------------------------------------------------------------------
def test_one_train_command_runs_both_stages_end_to_end_and_the_final_budget_counts_them(tmp_path):
    # A training smoke too: 2 envs x 16-step rollouts, one update per stage, validated, evaluable.
    config = small_config("savi", updates=2, val_every=1, val_episodes=1)
    runs = stage_runs(config, tmp_path / "out", SaviAgent)
    (first, first_dir), (second, second_dir) = runs
    assert first_dir == tmp_path / "out" / STAGE_ONE_DIR and second_dir == tmp_path / "out"
    assert (first.memory_size, first.steps, second.steps) == (1, 32, 32)  # 50/50 of 64 env steps
    assert second.freeze == SaviAgent.stage_two_freeze and second.reinit == SaviAgent.stage_two_reinit
    stage_one = Trainer(first, first_dir)
    records = [stage_one.run()]
    assert (first_dir / "best.pt").exists() and stage_one_result(first_dir) == str(first_dir / "best.pt")
    stage_two = Trainer(dataclasses.replace(second, init_from=stage_one_result(first_dir)), second_dir)
    assert stage_two.policy.memory_size == 150 and stage_two.policy.encoder_frozen
    kept, after = stage_one.policy.state_dict(), stage_two.policy.state_dict()
    for name, value in after.items():  # encoders, heads and descriptor kept, the memory's parts re-initialised
        if name.startswith(("actor.", "critic.", "descriptor.", "encoder.")):
            assert torch.equal(value, kept[name]), name
    assert not torch.equal(after["fusion.0.weight"], kept["fusion.0.weight"])
    assert not torch.equal(after["transformer.encoder.layers.0.linear1.weight"],
                           kept["transformer.encoder.layers.0.linear1.weight"])
    records.append(stage_two.run())
    assert all(np.isfinite(r["location_loss"]) and np.isfinite(r["loss"]) for r in records)
    agent = SaviAgent(checkpoint=str(second_dir / "best.pt"))
    assert agent.budget["training_stage_steps"] == [32, 32] and agent.budget["training_steps"] == 64
    assert agent.budget["training_labels"] == ["goal_vector"] and agent.policy.memory_size == 150
    assert stage_runs(small_config("savi", memory_size=1), tmp_path, SaviAgent) == [
        (small_config("savi", memory_size=1), tmp_path)]  # a stage given by hand runs alone
    assert len(stage_runs(small_config("savi", ablation="gru"), tmp_path, SaviAgent)) == 1
    assert len(stage_runs(small_config("smt"), tmp_path, SMTAgent)) == 2


def test_an_ablation_trains_stage_two_from_the_full_models_stage_one_and_its_budget_counts_both(tmp_path):
    full = tmp_path / "full"
    ablation = small_config("savi", updates=2, ablation="l-only")
    with pytest.raises(SavibenchError, match="holds no stage 1") as error:
        stage_runs(ablation, tmp_path / "l-only", SaviAgent, stage_one_from=full)
    assert "\n" not in str(error.value)
    (first, first_dir), _ = stage_runs(small_config("savi", updates=2), full, SaviAgent)
    stage_one = Trainer(first, first_dir)
    stage_one.run()
    with pytest.raises(SavibenchError, match="its stage 1 has 32 of 64 env steps; finish it first"):
        shared_stage_one(full, ablation, 64)
    [(second, second_dir)] = stage_runs(ablation, tmp_path / "l-only", SaviAgent, stage_one_from=full)
    assert second_dir == tmp_path / "l-only" and second.steps == 32 and second.ablation == "l-only"
    assert second.init_from == stage_one_result(first_dir) and second.reinit == SaviAgent.stage_two_reinit
    stage_two = Trainer(second, second_dir)
    kept, after = stage_one.policy.state_dict(), stage_two.policy.state_dict()
    assert all(torch.equal(after[name], kept[name]) for name in after if name.startswith("encoder."))
    stage_two.run()
    budget = SaviAgent(checkpoint=str(second_dir / "checkpoint.pt")).budget
    assert budget["training_stage_steps"] == [32, 32] and budget["training_steps"] == 64
    walls = [load_checkpoint(folder / "checkpoint.pt")["wall_seconds"] for folder in (first_dir, second_dir)]
    assert budget["training_wall_seconds"] == pytest.approx(sum(walls), abs=0.1)  # both stages' time, not the last's
    [(off, _)] = stage_runs(dataclasses.replace(ablation, ablation="off-policy"), tmp_path / "off", SaviAgent,
                            stage_one_from=full)
    assert off.reinit == (*SaviAgent.stage_two_reinit, "descriptor")  # its offline predictor, not stage 1's
    for config, message in ((small_config("smt", updates=2), "is a run of 'savi'"),
                            (small_config("savi", updates=2, memory_size=150), "is for an agent trained in two"),
                            (small_config("savi", updates=2, ablation="gru"), "does not apply to the 'gru' ablation")):
        with pytest.raises(SavibenchError, match=message):
            stage_runs(config, tmp_path / "other", SMTAgent if config.agent == "smt" else SaviAgent,
                       stage_one_from=full)


def test_stage_two_from_another_agent_preset_or_memory_size_is_refused_in_one_line(tmp_path):
    stage_one = Trainer(small_config("savi", updates=1, memory_size=1), tmp_path / "one")
    checkpoint = tmp_path / "one" / "checkpoint.pt"
    save_checkpoint(checkpoint, stage_one.checkpoint())  # an untrained stage 1 is enough here
    stage_two = {"freeze": SaviAgent.stage_two_freeze, "reinit": SaviAgent.stage_two_reinit}
    with pytest.raises(SavibenchError, match="trained for agent .savi., not .smt.") as error:
        Trainer(small_config("smt", init_from=str(checkpoint), **stage_two), tmp_path / "smt")
    assert "\n" not in str(error.value)
    payload = load_checkpoint(checkpoint, agent="savi")
    save_checkpoint(tmp_path / "paper.pt", {**payload, "preset": "paper"})
    with pytest.raises(SavibenchError, match="preset 'paper'"):
        Trainer(small_config("savi", init_from=str(tmp_path / "paper.pt"), **stage_two), tmp_path / "paper")
    save_checkpoint(tmp_path / "two.pt", {**payload, "config": {**payload["config"], "memory_size": 150}})
    with pytest.raises(SavibenchError, match="remembers 150 steps") as error:
        Trainer(small_config("savi", init_from=str(tmp_path / "two.pt"), **stage_two), tmp_path / "again")
    assert "\n" not in str(error.value)


def test_on_the_distractor_task_the_target_category_replaces_c_and_joins_the_memory_elements():
    keys = (*SaviAgent.observation_keys, "category")
    assert SaviAgent.observation_keys_for(keys) == keys and SMTAgent.observation_keys_for(keys) == keys
    torch.manual_seed(0)
    policy = SaviAgent.build_policy("cpu", keys, memory_size=4).eval()
    raw = observations(6, 2)
    raw["category"] = torch.nn.functional.one_hot(raw["category"], NUM_CATEGORIES).float()
    inputs = policy.prepare(raw)
    output = policy(inputs, policy.initial_state(2), episode_masks(6, 2))
    torch.testing.assert_close(output.aux["goal_descriptor"][..., :NUM_CATEGORIES], raw["category"])
    assert policy.descriptor.location.category_input
    plain = SaviAgent.build_policy("cpu", memory_size=4)
    assert policy.encoder.output_size == plain.encoder.output_size + NUM_CATEGORIES
    assert output.state["memory"].shape[-1] == plain.initial_state(1)["memory"].shape[-1] + NUM_CATEGORIES
    smt = SMTAgent.build_policy("cpu", keys, memory_size=4)
    assert smt.encoder.output_size == SMTAgent.build_policy("cpu", memory_size=4).encoder.output_size + NUM_CATEGORIES
