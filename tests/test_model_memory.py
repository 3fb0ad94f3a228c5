"""The memory queue: FIFO order, age shift, matching by track id (not slot), reset."""

import torch

from bridgead.model.memory import MemoryQueue

B, N, M, T, C = 2, 4, 2, 12, 3
TP, MP = 6, 3


def coded_motion(frame: int) -> torch.Tensor:
    """(B, N, M, T, C) whose values encode (frame, slot, mode, step): 1000 f + 100 n + 10 m + t."""
    f = torch.full((B, N, M, T), 1000.0 * frame)
    n = torch.arange(N).view(1, N, 1, 1) * 100.0
    m = torch.arange(M).view(1, 1, M, 1) * 10.0
    t = torch.arange(T).view(1, 1, 1, T) * 1.0
    return (f + n + m + t)[..., None].expand(-1, -1, -1, -1, C).clone()


def coded_plan(frame: int) -> torch.Tensor:
    f = torch.full((B, MP, TP), 1000.0 * frame)
    return (f + torch.arange(MP).view(1, MP, 1) * 10.0 + torch.arange(TP).view(1, 1, TP))[..., None].expand(
        -1, -1, -1, C).clone()


def push(mem: MemoryQueue, frame: int, ids: torch.Tensor, scores: torch.Tensor | None = None) -> None:
    scores = torch.zeros(B, N, M) if scores is None else scores
    mem.push(coded_motion(frame), scores, ids, coded_plan(frame))


def test_fifo_keeps_last_k_newest_first():
    mem = MemoryQueue(frames=3, cached_steps=T, plan_steps=TP)
    ids = torch.arange(N).expand(B, N)
    for frame in range(1, 6):
        push(mem, frame, ids)
    frames_held = (mem.state["motion"][0, :, 0, 0, 0, 0] // 1000).tolist()
    assert frames_held == [5.0, 4.0, 3.0]
    assert mem.state["valid"].all()


def test_age_shift_and_best_mode_for_mot2det():
    mem = MemoryQueue(frames=3, cached_steps=9, plan_steps=TP)
    ids = torch.arange(N).expand(B, N)
    scores = torch.zeros(B, N, M)
    scores[..., 1] = 1.0                               # mode 1 is every entry's best mode
    for frame in (1, 2, 3):
        push(mem, frame, ids, scores)
    hist = mem.motion_history(ids, t_m2m=6, embed_dims=C)
    m2m, m2d = hist["m2m"], hist["m2d"]                 # (B, N, M, 6, K, C), (B, N, K, C)
    assert hist["valid"].all()
    for k, frame in enumerate((3, 2, 1)):              # entry k is k + 1 frames old
        age = k + 1
        for i in range(6):
            # current step i reads the cached step i + age of the entry, same slot and mode
            assert m2m[0, 2, 1, i, k, 0] == 1000 * frame + 200 + 10 + i + age
        # Mot2Det: the step that predicted "now" (age - 1), best mode
        assert m2d[1, 3, k, 0] == 1000 * frame + 300 + 10 + (age - 1)
    p2p, valid = mem.plan_history(B, t_p2p=3, embed_dims=C, modes=MP, device=torch.device("cpu"))
    assert p2p.shape == (B, MP, 3, 3, C) and valid.all()
    for k, frame in enumerate((3, 2, 1)):
        for i in range(3):
            assert p2p[0, 2, i, k, 0] == 1000 * frame + 20 + i + k + 1


def test_history_follows_track_id_not_slot():
    mem = MemoryQueue(frames=2, cached_steps=T, plan_steps=TP)
    stored_ids = torch.tensor([[5, 7, 9, -1], [1, 2, 3, 4]])
    push(mem, 1, stored_ids)
    current = torch.tensor([[9, 5, 11, -1], [4, 3, 2, 1]])
    hist = mem.motion_history(current, t_m2m=6, embed_dims=C)
    valid = hist["valid"][..., 0]                          # newest entry
    assert valid[0].tolist() == [True, True, False, False]  # id 11 is new, -1 untracked
    assert valid[1].all()
    # id 9 was in slot 2, id 5 in slot 0: the values carry their original slot
    assert hist["m2d"][0, 0, 0, 0] // 100 % 10 == 2
    assert hist["m2d"][0, 1, 0, 0] // 100 % 10 == 0
    assert hist["m2d"][1, :, 0, 0].div(100, rounding_mode="floor").remainder(10).tolist() == [3, 2, 1, 0]
    assert (hist["m2m"][0, 2:] == 0).all()              # no history: zeros, masked out

    # Re-ordering the current slots permutes the histories with them: each id keeps its own.
    perm = torch.tensor([2, 0, 3, 1])
    hist_perm = mem.motion_history(current[:, perm], t_m2m=6, embed_dims=C)
    assert torch.equal(hist_perm["m2m"], hist["m2m"][:, perm])
    assert torch.equal(hist_perm["valid"], hist["valid"][:, perm])
    # Re-ordering the slots of the stored entry changes nothing either.
    mem2 = MemoryQueue(frames=2, cached_steps=T, plan_steps=TP)
    order = torch.tensor([3, 1, 0, 2])
    mem2.push(coded_motion(1)[:, order], torch.zeros(B, N, M), stored_ids[:, order], coded_plan(1))
    assert torch.equal(mem2.motion_history(current, 6, C)["m2m"], hist["m2m"])


def test_reset_mask_clears_only_that_stream():
    mem = MemoryQueue(frames=3, cached_steps=T, plan_steps=TP)
    ids = torch.arange(N).expand(B, N)
    push(mem, 1, ids)
    mem.reset(torch.tensor([True, False]))
    hist = mem.motion_history(ids, 6, C)
    assert not hist["valid"][0].any() and hist["valid"][1, :, 0].all()
    _, valid = mem.plan_history(B, 3, C, MP, torch.device("cpu"))
    assert valid[:, 0].tolist() == [False, True]
    mem.reset()
    assert mem.state is None
