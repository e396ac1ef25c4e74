"""Supervisor of paper Sec. IV (docs/control-design.md §1.7, PROPOSAL thresholds tuned in README).

(a) out-of-context controllers get S_i = 0 (infinite covariance);
(b) if V = sum S_i V_i (eq. 9) grows, every controller whose V_i grows is deactivated;
(c) a navigation-phase change (context set changes, or an energy jump) reactivates all;
(d) obstacle avoidance is never deactivated.
Robustness to sonar noise: moving averages, a sustained-growth count, debounced context
and a hold-off after each phase change.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class SupervisorConfig:
    window: int = 5  # samples of the V_i moving average, and growth lag
    sustain: int = 5  # samples the growth must persist
    eps_rel: float = 0.005  # growth threshold eps_i = eps_abs_i + eps_rel * V_i (README)
    eps_abs: Mapping[str, float] = field(
        default_factory=lambda: {"GS": 0.02, "CN": 0.05, "WF_L": 0.05, "WF_R": 0.05, "OA": 0.05}
    )
    eps_sys: float = 0.02  # system growth threshold (per window)
    jump: float = 0.2  # one-step V_i jump that signals new sensing (phase change)
    jump_names: tuple[str, ...] = ("CN", "WF_L", "WF_R")  # energies that jump with the context
    debounce: int = 3  # samples a context flag must hold before it counts as changed
    holdoff: float = 1.0  # s without deactivation after a phase change
    always_on: tuple[str, ...] = ("OA",)
    refractory: float = 0.0  # s: a controller deactivated for growth is not reactivated by a
    # phase change for this long (0 = paper behaviour; PROPOSAL ablation, README)


@dataclass(slots=True)
class SupervisorOutput:
    active: dict[str, bool]  # S_i used by the DIFs (context AND energy state)
    state: dict[str, bool]  # energy state (before context gating)
    system_energy: float
    phase_change: bool


class Supervisor:
    def __init__(self, names: Sequence[str], config: SupervisorConfig = SupervisorConfig()):
        self.names = tuple(names)
        self.cfg = config
        self.reset()

    def reset(self) -> None:
        n = self.cfg.window
        self.t = 0.0
        self.state = dict.fromkeys(self.names, True)
        self.ctx = dict.fromkeys(self.names, False)
        self.ctx_count = dict.fromkeys(self.names, 0)
        self.raw: dict[str, deque[float]] = {k: deque(maxlen=n) for k in self.names}
        self.avg: dict[str, deque[float]] = {k: deque(maxlen=n + 1) for k in self.names}
        self.grow_count = dict.fromkeys(self.names, 0)
        self.prev_v: dict[str, float | None] = dict.fromkeys(self.names, None)
        self.holdoff_until = 0.0
        self.started = False
        self.off_at = dict.fromkeys(self.names, -float("inf"))

    def _phase_change(self) -> None:
        for k in self.names:
            if self.t - self.off_at[k] < self.cfg.refractory:
                continue
            self.state[k] = True
            self.grow_count[k] = 0
            self.avg[k].clear()
            self.raw[k].clear()
        self.holdoff_until = self.t + self.cfg.holdoff

    def step(
        self,
        energies: Mapping[str, float],
        in_context: Mapping[str, bool],
        dt: float,
        event: bool = False,
        protect: tuple[str, ...] = (),
    ) -> SupervisorOutput:
        """``event``: a phase change sensed outside the context flags (e.g. an opening
        toward the goal appeared, README); ``protect``: not deactivated this step."""
        cfg = self.cfg
        names, state, ctx, ctx_count = self.names, self.state, self.ctx, self.ctx_count
        self.t += dt
        phase = event
        # (c) context changes, debounced against single spurious echoes
        if not self.started:
            for k in names:
                ctx[k] = in_context[k]
        else:
            for k in names:
                if in_context[k] != ctx[k]:
                    ctx_count[k] += 1
                    if ctx_count[k] >= cfg.debounce:
                        ctx[k] = in_context[k]
                        ctx_count[k] = 0
                        phase = True
                else:
                    ctx_count[k] = 0
        # (c) energy jumps of in-context sonar controllers
        prev_v = self.prev_v
        for k in cfg.jump_names:
            if k not in energies:
                continue
            v, pv = energies[k], prev_v[k]
            if in_context[k]:
                if pv is not None and v - pv > cfg.jump and state[k]:
                    phase = True
                prev_v[k] = v
            else:
                prev_v[k] = None
        self.started = True
        if phase:
            self._phase_change()
        # (b) growth monitoring on moving averages
        growing: dict[str, bool] = {}
        sys_growth = 0.0
        window, sustain, eps_rel = cfg.window, cfg.sustain, cfg.eps_rel
        raws, avgs, grow_count = self.raw, self.avg, self.grow_count
        for k in names:
            raw, avg = raws[k], avgs[k]
            if in_context[k]:
                raw.append(energies[k])
                avg.append(sum(raw, 0.0) / len(raw))
            else:
                raw.clear()
                avg.clear()
            if len(avg) > window:
                d = avg[-1] - avg[0]
                if state[k]:
                    sys_growth += d
                if d > cfg.eps_abs.get(k, 0.05) + eps_rel * avg[-1]:
                    grow_count[k] += 1
                    growing[k] = grow_count[k] >= sustain
                    continue
            grow_count[k] = 0
            growing[k] = sustain <= 0
        if self.t >= self.holdoff_until and sys_growth > cfg.eps_sys:
            for k in names:
                if growing[k] and k not in cfg.always_on and state[k] and k not in protect:
                    state[k] = False
                    self.off_at[k] = self.t
        always = cfg.always_on
        active: dict[str, bool] = {}
        on: list[float] = []  # the active controllers' energies
        for k in names:
            active[k] = a = (state[k] and in_context[k]) or k in always
            if a:
                on.append(energies[k])
        v = sum(on, 0.0)  # eq. 9
        return SupervisorOutput(active, dict(self.state), v, phase)
