"""An episodic memory of per-step embeddings for transformer policies (SAVi, SMT+Audio).

The memory of an env is its last ``size`` step elements (embeddings, with anything a policy wants kept
beside them, such as the raw pose) *of the current episode*; a validity mask hides empty slots and
elements of earlier episodes. It lives in the policy state as ``{"memory": (N, size, E), "valid": (N, size)}``
(oldest first), so the trainer and the rollout storage carry it like any state (:mod:`savibench.train.policy`).

:func:`memory_windows` gives, for every step of a time-major sequence, the window the policy attends over
at that step: the last ``size`` elements up to and including the step's own, taken from the state before
the sequence and the sequence's new elements. In the PPO update the new elements are recomputed with
gradient from the stored inputs, so each step's memory is rebuilt exactly as it was when acting, as the
external memory of SAVi's official rollout storage does (only the elements before the rollout come from
the stored state, without gradient).
"""

from __future__ import annotations

import torch


def empty_memory(num_envs: int, size: int, width: int, device: torch.device | None = None) -> dict[str, torch.Tensor]:
    """The memory state of ``num_envs`` fresh episodes: zeros, nothing valid."""
    return {"memory": torch.zeros(num_envs, size, width, device=device),
            "valid": torch.zeros(num_envs, size, dtype=torch.bool, device=device)}


def joined_memory(memory: torch.Tensor, elements: torch.Tensor) -> torch.Tensor:
    """The memory (N, M, E) before a sequence followed by the sequence's elements (T, N, E): (N, M + T, E),
    oldest first. Step t's window is ``joined[:, t + 1 : t + 1 + M]``."""
    return torch.cat([memory, elements.transpose(0, 1)], dim=1)


def memory_windows(state: dict[str, torch.Tensor], elements: torch.Tensor, masks: torch.Tensor
                   ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
    """Per-step memory windows of a sequence.

    ``state`` holds ``memory`` (N, M, E) and ``valid`` (N, M) before the sequence; ``elements`` (T, N, E) are
    the sequence's new elements; ``masks`` (T, N) are 0 where a new episode starts at that step (everything
    before it is then hidden). Returns the windows (T, N, M, E) (slot M - 1 holds the step's own element),
    their validity (T, N, M) and the memory state after the last step.
    """
    memory, valid = state["memory"], state["valid"]
    size = memory.shape[1]
    steps, num_envs = masks.shape
    joined = joined_memory(memory, elements)
    joined_valid = torch.cat([valid, torch.ones(num_envs, steps, dtype=torch.bool, device=valid.device)], dim=1)
    # Index (in `joined`) of the first element of the episode each step belongs to: the latest step <= t whose
    # mask is 0, else 0 (the episode continues from the state before the sequence).
    index = torch.arange(steps, device=masks.device).unsqueeze(1).expand(steps, num_envs)
    starts = torch.where(masks == 0, index + size, torch.zeros_like(index))
    first = torch.cummax(starts, dim=0).values  # (T, N)
    windows = joined.unfold(1, size, 1)[:, 1:]  # (N, T, E, M): window t covers joined[t + 1 : t + 1 + M]
    windows = windows.permute(1, 0, 3, 2)  # (T, N, M, E)
    window_valid = joined_valid.unfold(1, size, 1)[:, 1:].permute(1, 0, 2)  # (T, N, M)
    positions = index.unsqueeze(-1) + 1 + torch.arange(size, device=masks.device)  # (T, N, M) indices in joined
    window_valid = window_valid & (positions >= first.unsqueeze(-1))
    return windows, window_valid, {"memory": windows[-1], "valid": window_valid[-1]}
