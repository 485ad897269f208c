"""Stateful tests: arbitrary interleavings of deliveries and agent turns on CCP's tables (R1702).

The machine is named after the protocol model it drives (``CCPProtocolModel``): each rule takes
one enabled action of the model (deliver a message, end the deliveries, let an agent take its
turn, settle, move) chosen by Hypothesis, and the invariants are checked after every rule with
code written here, independently of the model's own checks.
"""

from __future__ import annotations

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from ostlab.properties import MODELS, CCPModel, build_instance
from ostlab.spec.machines import CCP, HCP, compute_global_state
from ostlab.spec.scenario import parse_scenario


class CCPProtocolModel(RuleBasedStateMachine):
    """R1702-R1705: CCP's module tables under any delivery order, delay and agent order."""

    @initialize(n=st.integers(1, 3), m=st.integers(0, 3), seed=st.integers(0, 50), d=st.integers(1, 2))
    def setup(self, n, m, seed, d):
        self.scenario = build_instance(n, m, seed=seed, latency=d)
        self.model = CCPModel(self.scenario, max_delay=d)
        self.state = self.model.initial()
        self.done = False

    def _actions(self):
        if getattr(self, "_cached", (None,))[0] is not self.state:
            self._cached = (self.state, self.model.actions(self.state))
        return self._cached[1]

    def _take(self, data, kinds):
        options = [a for a in self._actions() if a[0] in kinds]
        action = data.draw(st.sampled_from(options))
        self.state, bad = self.model.apply(self.state, action)
        assert bad is None, bad

    def _has(self, *kinds):
        return not self.done and any(a[0] in kinds for a in self._actions())

    @precondition(lambda self: self._has("deliver"))
    @rule(data=st.data())
    def deliver_a_message(self, data):
        self._take(data, ("deliver",))

    @precondition(lambda self: self._has("turns"))
    @rule(data=st.data())
    def end_deliveries(self, data):
        self._take(data, ("turns",))

    @precondition(lambda self: self._has("turn"))
    @rule(data=st.data())
    def agent_turn(self, data):
        self._take(data, ("turn",))

    @precondition(lambda self: self._has("settle", "move"))
    @rule(data=st.data())
    def settle_or_move(self, data):
        self._take(data, ("settle", "move"))
        end = self.model.is_terminal(self.state)
        assert end is True or end is False, end  # never deadlocked or late
        self.done = end is True

    @precondition(lambda self: self.done)
    @rule()
    def finished(self):
        """R1704: a terminal state has every object delivered and every agent in FINISH."""
        c = self.model.thaw(self.state)
        assert all(o[3] for o in c["objects"]) and all(a.modules[2] == "FINISH" for a in c["agents"])

    @invariant()
    def carriers_and_commitments_agree(self):
        """R1705: an object's commitment count is the number of agents WAITING or MOVING for it."""
        if not hasattr(self, "state"):
            return
        c = self.model.thaw(self.state)
        for i, count in enumerate(c["committed"]):
            holders = [a for a in c["agents"] if a.target == i and a.modules[2] in ("WAITING", "MOVING")]
            assert count == len(holders)
            pos, lifted, moved, delivered = c["objects"][i]
            movers = [a for a in holders if a.modules[2] == "MOVING"]
            if moved and not delivered:
                assert len(movers) >= self.scenario.objects[i].agents_needed
                assert all(a.pos == pos for a in movers)

    @invariant()
    def replicas_agree_and_states_project(self):
        """R1705: replicas are prefixes of one another; every agent is in one global state."""
        if not hasattr(self, "state"):
            return
        c = self.model.thaw(self.state)
        seqs = sorted((a.replica.assignments for a in c["agents"] if a.replica is not None), key=len)
        for short, long in zip(seqs, seqs[1:]):
            assert list(long[:len(short)]) == list(short)
        for a in c["agents"]:
            assert compute_global_state(CCP, *a.modules) in CCP.global_machine.states
        assert c["t"] <= self.model.budget


TestCCPProtocolModel = CCPProtocolModel.TestCase
TestCCPProtocolModel.settings = settings(
    settings.default, stateful_step_count=200, max_examples=max(10, settings.default.max_examples // 2),
    suppress_health_check=list(settings.default.suppress_health_check) + [HealthCheck.filter_too_much],
)


class HCPProtocolModel(CCPProtocolModel):
    """R1702-R1705 for HCP (chapter 13) with a deadlock scheme: R1333's two-agent scenario."""

    @initialize(scheme=st.sampled_from(["priority", "timeout"]), d=st.integers(1, 2))
    def setup(self, scheme, d):
        self.scenario = parse_scenario({
            "format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10}, "latency": d,
            "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                        {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]})
        self.model = MODELS["hcp"](self.scenario, max_delay=d, deadlock=scheme)
        self.state = self.model.initial()
        self.done = False

    @invariant()
    def replicas_agree_and_states_project(self):
        """R1314: every agent is in one HCP global state; time stays within the budget."""
        if not hasattr(self, "state"):
            return
        c = self.model.thaw(self.state)
        for a in c["agents"]:
            assert compute_global_state(HCP, *a.modules) in HCP.global_machine.states
        assert c["t"] <= self.model.budget


TestHCPProtocolModel = HCPProtocolModel.TestCase
TestHCPProtocolModel.settings = settings(
    settings.default, stateful_step_count=300, max_examples=max(5, settings.default.max_examples // 4),
    suppress_health_check=list(settings.default.suppress_health_check) + [HealthCheck.filter_too_much],
)
