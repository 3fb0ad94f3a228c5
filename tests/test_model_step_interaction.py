"""Step-level interactions mix only matching steps (history-enhanced motion, Mot2Plan)."""

import torch

from bridgead.model.config import get_config
from bridgead.model.memory import MemoryQueue
from bridgead.model.motion_planning import MotionModule, PlanningModule

B, N = 1, 5


def moved_steps(a: torch.Tensor, b: torch.Tensor, step_dim: int) -> list[int]:
    diff = (a - b).abs().movedim(step_dim, 0).flatten(1).amax(dim=1)
    return [int(i) for i in torch.nonzero(diff > 1e-6).flatten()]


def motion_with_memory(cfg, perturb: tuple[int, int] | None) -> torch.Tensor:
    """Q_mot after a memory of K frames; perturb = (entry age p, cached step j) changed."""
    torch.manual_seed(0)
    module = MotionModule(cfg).eval()
    k, m, c = cfg.memory_frames, cfg.motion_modes, cfg.embed_dims
    mem = MemoryQueue(k, cfg.t_mot, cfg.t_plan)
    ids = torch.arange(N)[None]
    g = torch.Generator().manual_seed(1)
    entries = [torch.randn(B, N, m, cfg.t_mot, c, generator=g) for _ in range(k)]
    if perturb is not None:
        age, step = perturb
        entries[age - 1][:, :, :, step] += 5.0
    for entry in reversed(entries):               # oldest first, so entry age p sits at slot p - 1
        mem.push(entry, torch.zeros(B, N, m), ids, torch.zeros(B, cfg.num_plan_queries, cfg.t_plan, c))
    hist = mem.motion_history(ids, cfg.t_m2m, c)
    agents = torch.randn(B, N, c, generator=g)
    with torch.no_grad():
        q, _, _ = module(agents, hist["m2m"], hist["valid"])
    return q                                      # (B, N, M, T, C)


def test_history_reaches_only_the_age_shifted_step_without_step_attention():
    cfg = get_config("cpu", step_self_attn=False)
    base = motion_with_memory(cfg, None)
    # entry 2 frames old, its cached step 5 predicted the time of the current step 3
    assert moved_steps(motion_with_memory(cfg, (2, 5)), base, step_dim=3) == [3]
    assert moved_steps(motion_with_memory(cfg, (1, 1)), base, step_dim=3) == [0]
    assert moved_steps(motion_with_memory(cfg, (3, 8)), base, step_dim=3) == [5]
    # cached steps that no current step reads (beyond T_m2m after the shift) change nothing
    assert moved_steps(motion_with_memory(cfg, (1, 10)), base, step_dim=3) == []


def test_step_self_attention_then_spreads_history_to_all_steps():
    cfg = get_config("cpu")
    base = motion_with_memory(cfg, None)
    assert moved_steps(motion_with_memory(cfg, (2, 5)), base, step_dim=3) == list(range(cfg.t_mot))


def plan_queries(cfg, perturb_step: int | None) -> torch.Tensor:
    torch.manual_seed(0)
    module = PlanningModule(cfg).eval()
    g = torch.Generator().manual_seed(2)
    c, m = cfg.embed_dims, cfg.motion_modes
    motion_q = torch.randn(B, N, m, cfg.t_mot, c, generator=g)
    scores = torch.randn(B, N, m, generator=g)
    if perturb_step is not None:
        motion_q[:, :, :, perturb_step] += 5.0
    with torch.no_grad():
        q, _, _ = module(torch.randn(B, c, generator=g), None, None, motion_q, scores,
                         torch.randn(B, N, c, generator=g))
    return q                                      # (B, Mp, T_plan, C)


def test_mot2plan_links_plan_step_t_to_motion_step_t_only():
    cfg = get_config("cpu", step_self_attn=False, his_plan=False)
    base = plan_queries(cfg, None)
    for t in (0, 2, 5):
        assert moved_steps(plan_queries(cfg, t), base, step_dim=2) == [t]
    assert moved_steps(plan_queries(cfg, 9), base, step_dim=2) == []   # beyond the planning horizon
    off = get_config("cpu", step_self_attn=False, his_plan=False, mot2plan=False)
    assert moved_steps(plan_queries(off, 2), plan_queries(off, None), step_dim=2) == []
