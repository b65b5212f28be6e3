"""The epoch agreement machine and prioritised planning round, by scripted and random schedules."""

from __future__ import annotations

import hashlib
import heapq
import random
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from hypothesis import given, settings
from hypothesis import strategies as st
from pytest import approx

from agent.protocol.epoch import (
    Action,
    Adopt,
    AnnounceDue,
    DigestMismatch,
    Drop,
    EpochMachine,
    EpochParams,
    PlanningRound,
    Replan,
    Republish,
    beats,
    round_seed,
)
from agent.swarm.messages import (
    AllocationDigest,
    EpochAnnounce,
    MemberSnapshot,
    PlanCommit,
    RejectReason,
    State,
    Status,
)

P = EpochParams()


def announce(epoch: int, announcer: str, members: Sequence[str]) -> EpochAnnounce:
    snaps = tuple(MemberSnapshot(m, (0.0, 0.0, 0.0)) for m in members)
    return EpochAnnounce(epoch, announcer, tuple(members), snaps, round_seed(0, epoch), 0.5)


def state(uav: str, epoch: int, announcer: str, digest: str = "") -> State:
    return State(
        uav, "i1", (0, 0, 0), None, (0, 0, 0), 1.0, Status.FLYING, epoch, digest, True, 0, announcer
    )


def commit(uav: str, epoch: int, rank: int, revision: int = 0) -> PlanCommit:
    return PlanCommit(epoch, uav, revision, rank, "top", ((0, 0, 30), (10, 0, 30)), 10.0, 0.0)


def dues(actions: Sequence[Action]) -> list[AnnounceDue]:
    return [a for a in actions if isinstance(a, AnnounceDue)]


def drops(actions: Sequence[Action]) -> list[RejectReason]:
    return [a.reason for a in actions if isinstance(a, Drop)]


# ----------------------------------------------------------------------------- scripted


def test_lowest_id_announces_once_the_membership_is_stable_for_the_debounce() -> None:
    m = EpochMachine("uav2")
    assert dues(m.notify_live({"uav2", "uav10"}, 0.0)) == []
    assert m.next_deadline_s() == approx(P.debounce_s)
    assert dues(m.poll(0.1)) == []
    (due,) = dues(m.poll(0.15))
    assert (due.epoch, due.members, due.announcer) == (1, ("uav2", "uav10"), "uav2")
    assert due.seed == round_seed(0, 1)
    other = EpochMachine("uav10")
    other.notify_live({"uav2", "uav10"}, 0.0)
    assert other.next_deadline_s() is None
    assert all(dues(other.poll(t / 10)) == [] for t in range(30))


def test_a_burst_of_changes_is_folded_but_not_delayed_past_max_delay() -> None:
    m = EpochMachine("uav1")
    live = {"uav1"}
    for i, t in enumerate([0.0, 0.1, 0.2, 0.3]):
        live.add(f"uav{i + 2}")
        assert dues(m.notify_live(live, t)) == []
    assert m.next_deadline_s() == approx(0.4)  # max_delay after the first change, not 0.3 + 0.15
    assert dues(m.poll(0.39)) == []
    (due,) = dues(m.poll(0.4))
    assert due.members == ("uav1", "uav2", "uav3", "uav4", "uav5")
    adopted = m.notify_announce(due.build({u: (0.0, 0.0, 0.0) for u in due.members}), 0.4)
    assert isinstance(adopted[0], Adopt) and adopted[0].plan_start_s == 0.4 + P.start_in_s
    assert dues(m.poll(1.0)) == [] and m.next_deadline_s() is None  # nothing left to announce


def test_the_first_epoch_waits_for_the_peers_still_climbing() -> None:
    """Issue 15: uav2 was up first, had not heard uav1, uav3 and uav4 were up too (0.2 s of
    debounce against 0.5 s between drains of idle States) and announced epoch 1 alone; in a
    3-UAV run epoch 1 flew with uav1 and uav2 only. The first epoch holds the whole fleet that
    launched: it waits for live peers not ready yet (up to first_wait_s)."""
    m2 = EpochMachine("uav2")
    assert dues(m2.notify_live({"uav2"}, 0.0, pending={"uav1", "uav3", "uav4"})) == []
    assert all(dues(m2.poll(t / 10)) == [] for t in range(1, 30))  # uav1 will announce
    m1 = EpochMachine("uav1")
    m1.notify_live({"uav1", "uav2"}, 1.0, pending={"uav3", "uav4"})
    assert m1.next_deadline_s() == approx(1.0 + P.first_wait_s)
    assert dues(m1.poll(1.5)) == []
    m1.notify_live({"uav1", "uav2", "uav3", "uav4"}, 2.0)
    (due,) = dues(m1.poll(2.0 + P.debounce_s))
    assert due.epoch == 1 and due.members == ("uav1", "uav2", "uav3", "uav4")


def test_a_peer_that_never_comes_up_delays_the_first_epoch_by_first_wait_s_only() -> None:
    m = EpochMachine("uav1")
    m.notify_live({"uav1", "uav2"}, 0.0, pending={"uav3"})
    steps = round(P.first_wait_s * 10)
    assert all(dues(m.poll(t / 10 - 0.01)) == [] for t in range(1, steps + 1))  # 10 Hz polls
    (due,) = dues(m.poll(P.first_wait_s))
    assert due.members == ("uav1", "uav2")
    # Once any epoch exists (a joiner, an agent restarted in flight) nobody waits.
    j = EpochMachine("uav1")
    j.notify_state(state("uav2", 3, "uav2"), 0.0)
    j.notify_live({"uav1", "uav2"}, 0.0, pending={"uav3"})
    (due,) = dues(j.poll(P.debounce_s))
    assert due.epoch == 4 and due.members == ("uav1", "uav2")


def test_stale_racing_foreign_and_far_future_announcements() -> None:
    m = EpochMachine("uav3")
    members = ("uav1", "uav2", "uav3")
    assert isinstance(m.notify_announce(announce(3, "uav2", members), 0.0)[0], Adopt)
    assert drops(m.notify_announce(announce(2, "uav1", members), 0.1)) == [RejectReason.STALE_EPOCH]
    # Same epoch, lower announcer wins; the reverse order is dropped.
    assert isinstance(m.notify_announce(announce(3, "uav1", members), 0.2)[0], Adopt)
    assert drops(m.notify_announce(announce(3, "uav2", members), 0.3)) == [RejectReason.STALE_EPOCH]
    assert m.notify_announce(announce(3, "uav1", members), 0.3) == []  # republication
    assert drops(m.notify_announce(announce(4, "uav1", ("uav1", "uav2")), 0.4)) == [
        RejectReason.NOT_MEMBER
    ]
    assert m.current_id == (3, "uav1") and m.highest_seen == 4
    far = announce(4 + P.max_epoch_jump + 1, "uav1", members)
    assert drops(m.notify_announce(far, 0.5)) == [RejectReason.FUTURE_EPOCH]
    assert drops(m.notify_digest(AllocationDigest(2, "uav1", "ab"), 0.6)) == [
        RejectReason.STALE_EPOCH
    ]
    assert drops(m.notify_commit(commit("uav1", 2, 0), 0.6)) == [RejectReason.STALE_EPOCH]
    assert beats((3, "uav2"), (2, "uav1")) and beats((3, "uav2"), (3, "uav10"))


def test_announcer_lost_mid_round_next_lowest_takes_over_with_a_higher_epoch() -> None:
    members = ("uav1", "uav2", "uav3")
    m2, m3 = EpochMachine("uav2"), EpochMachine("uav3")
    for m in (m2, m3):
        m.notify_live(members, 0.0)
        m.notify_announce(announce(1, "uav1", members), 0.0)
        m.poll(0.9)
    m3.notify_announce(announce(2, "uav1", members), 1.0)  # only uav3 got it; then uav1 dies
    for m in (m2, m3):
        m.notify_live(("uav2", "uav3"), 1.01)
    assert dues(m3.poll(1.5)) == []
    (due,) = dues(m2.poll(1.17))
    assert due.epoch == 2 and due.members == ("uav2", "uav3")
    ann = due.build({"uav2": (0.0, 0.0, 0.0), "uav3": (1.0, 0.0, 0.0)})
    m2.notify_announce(ann, 1.17)
    # uav3 keeps the dead announcer's epoch 2 (tie goes to the lower id) ...
    assert drops(m3.notify_announce(ann, 1.18)) == [RejectReason.STALE_EPOCH]
    # ... says so in its state, and uav2 answers with epoch 3, which uav3 adopts.
    m2.notify_state(state("uav3", 2, "uav1"), 1.2)
    (due,) = dues(m2.poll(1.2 + P.debounce_s))
    assert due.epoch == 3
    ann3 = due.build({"uav2": (0.0, 0.0, 0.0), "uav3": (1.0, 0.0, 0.0)})
    m2.notify_announce(ann3, 1.4)
    assert isinstance(m3.notify_announce(ann3, 1.41)[0], Adopt)
    assert m2.current_id == m3.current_id == (3, "uav2")
    m2.notify_state(state("uav3", 3, "uav2"), 1.5)
    assert m2.poll(2.0) == [] and m2.poll(2.5) == []


def test_frozen_then_resumed_lowest_agent_listens_before_announcing() -> None:
    m1 = EpochMachine("uav1")
    everyone = ("uav1", "uav2", "uav3")
    m1.notify_live(everyone, 0.0)
    (due,) = dues(m1.poll(0.2))
    m1.notify_announce(due.build(dict.fromkeys(everyone, (0.0, 0.0, 0.0))), 0.2)
    # Frozen from 0.3 to 5.0: the others moved on to epoch 4 without uav1.
    m1.notify_live(("uav1",), 5.0)
    assert dues(m1.poll(5.5)) == []  # would be due (live set changed), but it is quiet
    assert drops(m1.notify_announce(announce(4, "uav2", ("uav2", "uav3")), 5.1)) == [
        RejectReason.NOT_MEMBER
    ]
    m1.notify_live(everyone, 5.2)
    m1.notify_state(state("uav2", 4, "uav2"), 5.3)
    assert dues(m1.poll(5.9)) == []
    (due,) = dues(m1.poll(6.0 + 0.01))
    assert due.epoch == 5 and due.members == everyone  # beats the others' epoch 4


def test_lagging_member_gets_the_announcement_again() -> None:
    m = EpochMachine("uav1")
    m.notify_live(("uav1", "uav2"), 0.0)
    (due,) = dues(m.poll(0.2))
    ann = due.build({"uav1": (0.0, 0.0, 0.0), "uav2": (0.0, 0.0, 0.0)})
    m.notify_announce(ann, 0.2)
    assert m.notify_state(state("uav2", 0, ""), 0.3) == []  # within the grace period
    again = EpochAnnounce(ann.epoch, "uav1", ann.members, ann.snapshot, ann.seed, -0.1)
    (rep,) = m.notify_state(state("uav2", 0, ""), 0.8)
    assert isinstance(rep, Republish) and rep.announce.start_in_s == approx(again.start_in_s)
    assert replace(rep.announce, start_in_s=-0.1) == again
    late = EpochMachine("uav2")
    (adopt,) = late.notify_announce(rep.announce, 0.8)
    assert isinstance(adopt, Adopt) and adopt.plan_start_s == approx(0.7)  # same as uav1's
    assert m.notify_state(state("uav2", 0, ""), 0.9) == []  # rate limited
    m.notify_state(state("uav2", 1, "uav1"), 1.0)
    assert m.poll(1.9) == []


def test_digests_and_commits_that_overtake_their_announcement_are_kept() -> None:
    members = ("uav1", "uav2", "uav3")
    m = EpochMachine("uav3")
    assert m.notify_digest(AllocationDigest(1, "uav1", "aa"), 0.0) == []
    assert m.notify_digest(AllocationDigest(1, "uav2", "bb"), 0.0) == []
    assert m.notify_commit(commit("uav1", 1, 0), 0.0) == []
    adopt = m.notify_announce(announce(1, "uav1", members), 0.1)[0]
    assert isinstance(adopt, Adopt)
    assert adopt.round.constraints() == (commit("uav1", 1, 0),)
    assert m.set_own_digest("aa") == [DigestMismatch(1, "uav2", "bb", "aa")]
    agreement = m.agreement()
    assert agreement is not None and not agreement.complete
    assert (agreement.agreed, agreement.mismatched) == (("uav1", "uav3"), ("uav2",))


# ----------------------------------------------------------------------------- planning


def test_prioritised_planning_replans_only_on_conflicting_higher_commits() -> None:
    members = ("uav1", "uav2", "uav3")
    ann = announce(1, "uav1", members)
    far = ((0.0, 0.0, 30.0), (10.0, 0.0, 30.0))

    def conflicts(own: PlanCommit, other: PlanCommit) -> bool:
        return other.channel == own.channel

    top = PlanningRound(ann, "uav1", conflicts)
    mid = PlanningRound(ann, "uav2", conflicts)
    assert top.needs_plan and mid.needs_plan and top.higher == () and mid.higher == ("uav1",)
    c1 = top.commit("top", far, 10.0, 0.0)
    c2 = mid.commit("top", far, 10.0, 0.0)  # planned before c1 arrived
    assert top.on_commit(c2) == []  # lower priority never makes it replan
    assert mid.on_commit(c1) == [Replan(1, "uav1")]
    c1b = PlanCommit(1, "uav1", 1, 0, "top", far, 10.0, 0.0)
    assert mid.on_commit(c1b) == []  # folded into the pending replan
    assert mid.constraints() == (c1b,)
    c2b = mid.commit("bottom", far, 10.0, 0.0)
    assert (c2b.revision, mid.replans, mid.needs_plan) == (1, 1, False)
    assert mid.on_commit(PlanCommit(1, "uav1", 2, 0, "top", far, 10.0, 0.0)) == []  # no conflict
    assert drops(mid.on_commit(c1)) == [RejectReason.STALE_EPOCH]  # old revision
    assert drops(mid.on_commit(commit("uav3", 1, 0))) == [RejectReason.OUT_OF_RANGE]
    assert drops(mid.on_commit(commit("uav9", 1, 2))) == [RejectReason.NOT_MEMBER]
    assert top.replans == 0 and not top.needs_plan


def test_a_conflicting_commit_that_arrives_while_planning_keeps_the_round_dirty() -> None:
    ann = announce(1, "uav1", ("uav1", "uav2"))
    wps = ((0.0, 0.0, 30.0), (10.0, 0.0, 30.0))
    low = PlanningRound(ann, "uav2")
    assert low.constraints() == ()  # planning starts with nothing committed above
    assert low.on_commit(PlanCommit(1, "uav1", 0, 0, "top", wps, 10.0, 0.0)) == []
    low.commit("top", wps, 10.0, 0.0)
    assert low.needs_plan  # the plan did not know uav1's commit
    assert len(low.constraints()) == 1
    low.commit("bottom", wps, 10.0, 0.0)
    assert not low.needs_plan and low.replans == 1


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 6), seed=st.integers(0, 2**32 - 1))
def test_random_asynchronous_planning_terminates_within_the_bound(n: int, seed: int) -> None:
    """Every agent replans at most 2**rank - 1 times and ends planned against the final commits."""
    rng = random.Random(seed)
    members = tuple(f"uav{i}" for i in range(1, n + 1))
    ann = announce(1, "uav1", members)
    rounds = {m: PlanningRound(ann, m) for m in members}  # every higher commit conflicts
    inflight: list[tuple[str, PlanCommit]] = []
    steps = 0
    while steps < 10_000:
        steps += 1
        ready = [m for m, r in rounds.items() if r.needs_plan]
        if not ready and not inflight:
            break
        if ready and (not inflight or rng.random() < 0.5):
            me = rng.choice(ready)
            rounds[me].constraints()
            c = rounds[me].commit("top", ((0, 0, 30), (1, 0, 30)), 10.0, 0.0)
            inflight += [(other, c) for other in members if other != me]
        else:
            dst, c = inflight.pop(rng.randrange(len(inflight)))
            rounds[dst].on_commit(c)
    final = {m: r.own for m, r in rounds.items()}
    for rank, m in enumerate(members):
        r = rounds[m]
        assert r.replans <= 2**rank - 1
        assert r.constraints() == tuple(final[h] for h in r.higher)
    assert rounds["uav1"].replans == 0


# ----------------------------------------------------------------------------- random swarm


@dataclass(order=True)
class _Msg:
    t: float
    seq: int
    dst: str = field(compare=False)
    msg: object = field(compare=False)


class Swarm:
    """A simulated network: per-message random delays, per-observer liveliness delays."""

    def __init__(self, ids: Sequence[str], rng: random.Random) -> None:
        self.rng = rng
        self.t = 0.0
        self.machines: dict[str, EpochMachine] = {}
        self.alive: set[str] = set()
        self.frozen: set[str] = set()
        self.views: dict[str, set[str]] = {}
        self.queue: list[_Msg] = []
        self.view_changes: list[tuple[float, int, str, str, bool]] = []
        self.last_view_s: dict[tuple[str, str], float] = {}
        self.seq = 0
        for i in ids:
            self.join(i)

    def _push(self, t: float, dst: str, msg: object) -> None:
        self.seq += 1
        heapq.heappush(self.queue, _Msg(t, self.seq, dst, msg))

    def _view(self, observer: str, uav: str, alive: bool, delay_s: float) -> None:
        """Liveliness changes of one token reach one observer in order (FIFO per pair)."""
        self.seq += 1
        at_s = max(self.t + delay_s, self.last_view_s.get((observer, uav), 0.0))
        self.last_view_s[observer, uav] = at_s
        self.view_changes.append((at_s, self.seq, observer, uav, alive))

    def join(self, uav: str) -> None:
        self.machines[uav] = EpochMachine(uav)
        self.alive.add(uav)
        self.views[uav] = {uav}
        for other in self.alive:
            self._view(other, uav, True, self.rng.uniform(0.0, 0.05))
            self._view(uav, other, True, self.rng.uniform(0.0, 0.05))

    def kill(self, uav: str) -> None:
        if len(self.alive) <= 1 or uav not in self.alive:
            return
        self.alive.discard(uav)
        self.frozen.discard(uav)
        for other in self.alive:
            self._view(other, uav, False, self.rng.uniform(0.0, 0.6))

    def freeze(self, uav: str) -> None:
        if uav in self.alive - self.frozen and len(self.alive - self.frozen) > 1:
            self.frozen.add(uav)
            for other in self.alive - {uav}:
                self._view(other, uav, False, self.rng.uniform(0.3, 0.6))

    def resume(self, uav: str) -> None:
        if uav in self.frozen:
            self.frozen.discard(uav)
            self.views[uav] = {uav}  # its own transports timed out too
            self.handle(uav, self.machines[uav].notify_live(self.views[uav], self.t))
            for other in self.alive - self.frozen - {uav}:
                self._view(other, uav, True, self.rng.uniform(0.0, 0.1))
                self._view(uav, other, True, self.rng.uniform(0.0, 0.1))

    def broadcast(self, src: str, msg: object) -> None:
        """To every peer that is connected to ``src`` (whose view has it): others miss it."""
        for dst in self.alive - {src}:
            if src in self.views[dst]:
                self._push(self.t + self.rng.uniform(0.0, 0.03), dst, msg)

    def handle(self, uav: str, actions: list[Action]) -> None:
        m = self.machines[uav]
        while actions:
            a = actions.pop(0)
            if isinstance(a, AnnounceDue):
                ann = a.build({u: (0.0, 0.0, 0.0) for u in a.members})
                self.broadcast(uav, ann)
                actions += m.notify_announce(ann, self.t)
            elif isinstance(a, Republish):
                self.broadcast(uav, a.announce)
            elif isinstance(a, Adopt):
                text = f"{a.announce.members}{a.announce.seed}".encode()
                digest = hashlib.sha256(text).hexdigest()
                actions += m.set_own_digest(digest)
                if self.rng.random() < 0.7:  # the States carry it too
                    self.broadcast(uav, AllocationDigest(a.announce.epoch, uav, digest))

    def deliver(self, uav: str, msg: object) -> list[Action]:
        m = self.machines[uav]
        if isinstance(msg, EpochAnnounce):
            return m.notify_announce(msg, self.t)
        if isinstance(msg, AllocationDigest):
            return m.notify_digest(msg, self.t)
        assert isinstance(msg, State)
        return m.notify_state(msg, self.t)

    def run(self, until_s: float, dt: float = 0.05) -> None:
        while self.t < until_s:
            self.t = round(self.t + dt, 6)
            running = self.alive - self.frozen
            self.view_changes.sort()
            while self.view_changes and self.view_changes[0][0] <= self.t:
                _, _, obs, uav, alive = self.view_changes.pop(0)
                if obs in running:
                    (self.views[obs].add if alive else self.views[obs].discard)(uav)
                    self.handle(obs, self.machines[obs].notify_live(self.views[obs], self.t))
            while self.queue and self.queue[0].t <= self.t:
                item = heapq.heappop(self.queue)
                if item.dst in running:
                    self.handle(item.dst, self.deliver(item.dst, item.msg))
            for uav in sorted(running):
                m = self.machines[uav]
                self.handle(uav, m.poll(self.t))
                if round(self.t / dt) % 4 == 0:  # 5 Hz state
                    epoch, announcer = m.current_id or (0, "")
                    self.broadcast(uav, state(uav, epoch, announcer, m.own_digest))


faults = st.lists(
    st.tuples(
        st.floats(0.0, 3.0),
        st.sampled_from(["kill", "join", "freeze"]),
        st.integers(1, 6),
    ),
    max_size=5,
)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 5), schedule=faults, seed=st.integers(0, 2**32 - 1))
def test_random_faults_converge_to_one_epoch_among_the_live_agents(
    n: int, schedule: list[tuple[float, str, int]], seed: int
) -> None:
    swarm = Swarm([f"uav{i}" for i in range(1, n + 1)], random.Random(seed))
    frozen_until: list[tuple[float, str]] = []
    for at_s, kind, idx in sorted(schedule):
        swarm.run(at_s)
        uav = f"uav{idx}"
        if kind == "kill":
            swarm.kill(uav)
        elif kind == "join" and uav not in swarm.machines:
            swarm.join(uav)
        elif kind == "freeze":
            swarm.freeze(uav)
            frozen_until.append((at_s + 1.5, uav))
        for t, f in list(frozen_until):
            if t <= swarm.t:
                swarm.resume(f)
                frozen_until.remove((t, f))
    for _, f in frozen_until:
        swarm.run(swarm.t + 1.5)
        swarm.resume(f)
    swarm.run(swarm.t + 6.0)
    live = sorted(swarm.alive)
    ids = {u: swarm.machines[u].current_id for u in live}
    assert len(set(ids.values())) == 1, ids
    current = swarm.machines[live[0]].current
    assert current is not None and list(current.members) == sorted(live, key=_natural)
    for u in live:
        agreement = swarm.machines[u].agreement()
        assert agreement is not None and agreement.complete, (u, agreement)


def _natural(uav: str) -> int:
    return int(uav[3:])


@given(skews_s=st.lists(st.floats(-30.0, 30.0), min_size=2, max_size=5))
@settings(max_examples=30, deadline=None)
def test_plan_clocks_start_together_whatever_the_agents_clock_offsets(
    skews_s: list[float],
) -> None:
    """Nothing absolute on the wire: each agent's plan start, on true time, is the same."""
    members = tuple(f"uav{i}" for i in range(1, len(skews_s) + 1))
    ann = announce(3, "uav1", members)
    true_arrival_s = 100.0
    starts = []
    for uav, skew_s in zip(members, skews_s, strict=True):
        m = EpochMachine(uav)
        (adopt,) = m.notify_announce(ann, true_arrival_s + skew_s)  # its own clock
        assert isinstance(adopt, Adopt)
        starts.append(adopt.plan_start_s - skew_s)
    assert max(starts) - min(starts) < 1e-9
