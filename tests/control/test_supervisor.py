from __future__ import annotations

from control.supervisor import Supervisor, SupervisorConfig

NAMES = ("CN", "GS", "OA")
CTX = {"CN": True, "GS": True, "OA": True}


def _run(sup: Supervisor, seq, ctx=CTX):  # type: ignore[no-untyped-def]
    out = None
    for e in seq:
        out = sup.step(e, ctx, 0.1)
    return out


def test_growing_controller_deactivated_when_system_grows() -> None:
    sup = Supervisor(NAMES)
    # GS energy grows steadily (robot passing the goal), CN decays, OA flat
    seq = [{"CN": 0.5 * 0.95**k, "GS": 10.0 + 0.2 * k, "OA": 0.0} for k in range(60)]
    out = _run(sup, seq)
    assert out is not None
    assert not out.active["GS"] and out.active["CN"] and out.active["OA"]
    assert out.system_energy == seq[-1]["CN"]  # eq. 9 over active controllers


def test_no_deactivation_while_system_energy_falls() -> None:
    sup = Supervisor(NAMES)
    # CN grows a little but GS falls faster: V decreases -> nobody is removed (Sec. IV)
    seq = [{"CN": 0.1 + 0.01 * k, "GS": 20.0 - 0.3 * k, "OA": 0.0} for k in range(40)]
    out = _run(sup, seq)
    assert out is not None and all(out.active.values())


def test_oa_never_deactivated() -> None:
    sup = Supervisor(NAMES)
    seq = [{"CN": 0.1, "GS": 5.0 + 0.2 * k, "OA": 0.01 * k * k} for k in range(60)]
    out = _run(sup, seq)
    assert out is not None and out.active["OA"] and not out.active["GS"]


def test_phase_change_on_context_reactivates_all() -> None:
    sup = Supervisor(NAMES)
    grow = [{"CN": 0.1, "GS": 10.0 + 0.2 * k, "OA": 0.0} for k in range(60)]
    _run(sup, grow)
    assert not sup.state["GS"]
    lost = {"CN": False, "GS": True, "OA": True}
    flags = [sup.step({"CN": 0.1, "GS": 22.0, "OA": 0.0}, lost, 0.1).phase_change for _ in range(5)]
    assert flags == [False, False, True, False, False]  # debounced (3 samples), once
    assert sup.state["GS"]
    # hold-off: GS keeps growing but stays active for 1 s after the phase change (2 samples
    # of it have passed above) ...
    for k in range(7):
        out = sup.step({"CN": 0.1, "GS": 22.0 + 0.2 * k, "OA": 0.0}, lost, 0.1)
        assert out.active["GS"]
    # ... and is deactivated once the hold-off is over and the growth persists
    for k in range(7, 27):
        out = sup.step({"CN": 0.1, "GS": 22.0 + 0.2 * k, "OA": 0.0}, lost, 0.1)
    assert not out.active["GS"]


def test_single_spurious_context_flip_is_ignored() -> None:
    sup = Supervisor(NAMES)
    e = {"CN": 0.1, "GS": 10.0, "OA": 0.0}
    sup.step(e, CTX, 0.1)
    out = sup.step(e, {"CN": False, "GS": True, "OA": True}, 0.1)
    assert not out.phase_change and not out.active["CN"]  # gated now, but no phase change
    out = sup.step(e, CTX, 0.1)
    assert not out.phase_change and out.active["CN"]


def test_energy_jump_is_a_phase_change() -> None:
    sup = Supervisor(NAMES, SupervisorConfig(jump=0.2))
    sup.step({"CN": 0.05, "GS": 5.0, "OA": 0.0}, CTX, 0.1)
    out = sup.step({"CN": 0.5, "GS": 5.0, "OA": 0.0}, CTX, 0.1)
    assert out.phase_change


def test_external_event_reactivates_and_protect_keeps() -> None:
    from control.supervisor import Supervisor, SupervisorConfig

    names = ("GS", "OA")
    ctx = {"GS": True, "OA": True}
    sup = Supervisor(names, SupervisorConfig(holdoff=0.0))
    v = 1.0
    out = None
    for _ in range(30):  # GS energy keeps growing -> deactivated
        v += 0.2
        out = sup.step({"GS": v, "OA": 0.0}, ctx, 0.1)
    assert out is not None and not out.active["GS"]
    out = sup.step({"GS": v, "OA": 0.0}, ctx, 0.1, event=True)  # an opening toward the goal
    assert out.phase_change and out.active["GS"]
    sup2 = Supervisor(names, SupervisorConfig(holdoff=0.0))
    for _ in range(30):
        v += 0.2
        out = sup2.step({"GS": v, "OA": 0.0}, ctx, 0.1, protect=("GS",))
    assert out.active["GS"]
