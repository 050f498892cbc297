"""SMT+Audio's scene-memory policy: the memory it attends over, the previous action it reads, its stages.

Runs use one train episode, two envs and 16-step rollouts (the cpu widths).
"""

from __future__ import annotations

import torch
from savibench_agents.smt import SMTAgent
from test_train import small_config

from savibench.train.memory import memory_windows
from savibench.train.policy import NO_PREVIOUS_ACTION, PREVIOUS_ACTION
from savibench.train.scene_memory import relative_poses
from savibench.train.stages import check_parts
from savibench.train.trainer import Trainer


def random_inputs(policy, steps: int, envs: int, seed: int = 0) -> dict:
    generator = torch.Generator().manual_seed(seed)
    observations = {"rgb": torch.randint(0, 255, (steps, envs, 64, 64, 3), dtype=torch.uint8, generator=generator),
                    "depth": torch.rand(steps, envs, 64, 64, 1, generator=generator),
                    "spectrogram": torch.rand(steps, envs, 65, 26, 2, generator=generator),
                    "pose": torch.rand(steps, envs, 4, generator=generator),
                    PREVIOUS_ACTION: torch.randint(0, 5, (steps, envs), generator=generator)}
    return policy.prepare(observations)


def test_relative_poses_put_memory_elements_in_the_current_agent_frame():
    # Current pose: 2 m forward of the start, turned left by 90 degrees, at step 5. The element stored at the
    # start (origin, heading 0, step 0) is 2 m behind in the start frame, offset (-2, 0); facing left, "behind
    # in the start frame" is to the agent's left: R(h)^T with h = pi/2 maps (-2, 0) to (0, -2), 2 m leftward.
    current = torch.tensor([2.0, 0.0, torch.pi / 2, 5.0])
    stored = torch.tensor([[0.0, 0.0, 0.0, 0.0], [2.0, 0.0, torch.pi / 2, 5.0]])
    relative = relative_poses(stored, current)
    torch.testing.assert_close(relative[0], torch.tensor([0.0, -2.0, 0.0, -1.0, torch.exp(torch.tensor(-5.0))]),
                               atol=1e-6, rtol=0)
    torch.testing.assert_close(relative[1], torch.tensor([0.0, 0.0, 1.0, 0.0, 1.0]), atol=1e-6, rtol=0)


def test_the_policy_attends_to_its_episodes_memory_and_only_with_a_memory():
    torch.manual_seed(0)
    policy = SMTAgent.build_policy("cpu", memory_size=8).eval()
    inputs = random_inputs(policy, 6, 2)
    masks = torch.ones(6, 2)
    masks[0] = 0
    masks[3, 1] = 0  # env 1 starts a new episode at step 3
    output = policy(inputs, policy.initial_state(2), masks)
    assert output.logits.shape == (6, 2, 4) and output.values.shape == (6, 2)
    assert output.state["valid"].sum(1).tolist() == [6, 3]  # the last steps of the current episode only
    changed = {key: value.clone() for key, value in inputs.items()}
    changed["rgb"][0, 0] = 1.0 - changed["rgb"][0, 0]  # what env 0 saw at its first step
    again = policy(changed, policy.initial_state(2), masks)
    assert not torch.allclose(again.logits[5, 0], output.logits[5, 0])  # remembered at step 5
    changed = {key: value.clone() for key, value in inputs.items()}
    changed["rgb"][1, 1] = 1.0 - changed["rgb"][1, 1]  # env 1's previous episode
    again = policy(changed, policy.initial_state(2), masks)
    torch.testing.assert_close(again.logits[3:, 1], output.logits[3:, 1])  # forgotten at the new episode
    torch.manual_seed(0)
    memoryless = SMTAgent.build_policy("cpu", memory_size=1).eval()
    changed = {key: value.clone() for key, value in inputs.items()}
    changed["rgb"][0, 0] = 1.0 - changed["rgb"][0, 0]
    torch.testing.assert_close(memoryless(changed, memoryless.initial_state(2), masks).logits[1:],
                               memoryless(inputs, memoryless.initial_state(2), masks).logits[1:])


def test_training_stores_the_previous_action_and_a_second_stage_names_its_parts(tmp_path):
    trainer = Trainer(small_config("smt", updates=1, memory_size=1), tmp_path / "stage1")
    trainer.run()
    storage = trainer.storage
    previous, actions, masks = storage.inputs[PREVIOUS_ACTION], storage.actions, storage.masks
    steps = storage.steps
    for t in range(1, steps):
        continuing = masks[t] == 1
        assert torch.equal(previous[t][continuing], actions[t - 1][continuing])
        assert (previous[t][~continuing] == NO_PREVIOUS_ACTION).all()
    assert trainer.collector.state["memory"].shape[1] == 1
    check_parts(trainer.policy, (*SMTAgent.stage_two_freeze, *SMTAgent.stage_two_reinit), "--freeze")
    second = Trainer(small_config("smt", updates=2, init_from=str(tmp_path / "stage1" / "checkpoint.pt"),
                                  freeze=SMTAgent.stage_two_freeze, reinit=SMTAgent.stage_two_reinit),
                     tmp_path / "stage2")
    assert second.policy.memory_size == 150
    frozen = {name for name, p in second.policy.named_parameters() if not p.requires_grad}
    assert frozen == {name for name, _ in second.policy.named_parameters() if name.startswith("encoder.")}
    second.run()
    agent = SMTAgent(checkpoint=str(tmp_path / "stage2" / "checkpoint.pt"))
    assert agent.budget["training_stage_steps"] == [32, 64] and agent.policy.memory_size == 150


def test_memory_windows_of_the_policy_match_the_library_contract():
    state = {"memory": torch.zeros(1, 2, 1), "valid": torch.zeros(1, 2, dtype=torch.bool)}
    elements, masks = torch.tensor([[[1.0]], [[2.0]], [[3.0]]]), torch.tensor([[0.0], [1], [1]])
    windows, valid, _ = memory_windows(state, elements, masks)
    assert windows[2, 0, :, 0].tolist() == [2.0, 3.0] and valid[0, 0].tolist() == [False, True]
