"""Deliberately wrong implementations: ostlab's server with one rule broken.

Usage: ``python wrong.py MODE`` with MODE one of
``tie_reversed`` (R705: among equally cheap agents the *highest* ids are assigned),
``carry_off_by_one`` (R705: finish = M_p + dist(l_p, d_p) + 1),
``skips_waiting`` (R803: an agent lifts its object as soon as it reaches it, without waiting),
``coordinator_late`` (R1413: the coordinator applies each result one step late),
``batch_early`` (R1421: a ccp-batch agent starts a batch when K - 1 objects wait),
``batch_index_from_1`` (R1428: ccp-batch's decisions number their batches from 1; a trace no check of
R1863 refuses, which R1864's exact judging fails),
``search_done_lies`` (R501: a search_done message claims one find more than the agent made),
``hcp_manhattan`` (R1323: an HCP requester ranks offers by Manhattan distance),
``hcp_offer_lowest_id`` (R1322: a free HCP agent offers to the held request of the lowest requester id),
``hcp_never_abandons`` (R1331: an outranked HCP requester keeps its request),
``hcp_finishes_early`` (R1340: an idle HCP agent finishes without knowing the task is done),
``hcp_returns_to_waypoint`` (R1305: a RETURNING HCP agent walks to its next waypoint, not its resume point),
``hcp_search_done_with_position`` (R1829: HCP's search_done carries CCP's position field),
``hcp_offer_broadcast`` (R1829: an HCP offer is broadcast instead of sent to the requester),
``hcp_release_current_attempt`` (R1323, CONFORMANCE R1858: an HCP requester's releases name its open attempt,
not the attempt of the offer they answer),
``hcp_senses_while_helping`` (R1304: an HCP agent senses its objects in any motion state),
``world_ignored`` (R713, R1834: the metric, the start and the sweep are ignored at every level, as if
every world had the defaults).
"""

import sys

import ostlab.spec.coordination as coordination
from ostlab.harness import player
from ostlab.harness.serve import serve
from ostlab.spec.world import get_distance

MODE = sys.argv[1]

if MODE == "tie_reversed":
    def _ranked_agents(state, object_id):
        return sorted(((coordination.get_reach_cost(state, object_id, j), -j) for j in state.cost))

    def compute_assigned_agents(state, object_id):
        need = state.objects[object_id].agents_needed
        return tuple(sorted(-j for _, j in _ranked_agents(state, object_id)[:need]))

    coordination.compute_assigned_agents = compute_assigned_agents
elif MODE == "carry_off_by_one":
    original = coordination.process_assignment

    def process_assignment(state, object_id):
        obj = state.objects[object_id]
        start = coordination.compute_threshold(state, object_id)
        finish = start + get_distance(obj.location, obj.destination) + 1
        agents = coordination.compute_assigned_agents(state, object_id)
        for j in agents:
            state.cost[j] = finish
            state.location[j] = obj.destination
        state.unscheduled.remove(object_id)
        a = coordination.Assignment(object_id, agents, start, finish)
        state.assignments.append(a)
        return a

    coordination.process_assignment = process_assignment
    player.process_assignment = process_assignment
    import ostlab.refimpl.ccp as ccp

    ccp.process_assignment = process_assignment
elif MODE == "skips_waiting":
    player.CCPAgentPlayer.event_enough_agents = lambda self: True
elif MODE == "coordinator_late":
    right = player.CoordinatorAgentPlayer.event_result_in

    def event_result_in(self):
        return right(self) and (self.id != 0 or self.step_no > self.result_at)

    player.CoordinatorAgentPlayer.event_result_in = event_result_in
elif MODE == "batch_early":
    from ostlab.spec.variants import compute_batch_trigger

    player.compute_batch_trigger = lambda announced, batched, k: compute_batch_trigger(announced + 1, batched, k)
elif MODE == "batch_index_from_1":
    from ostlab.refimpl import ccp_variants

    _extra = ccp_variants.BatchLogic.get_decision_extra

    def get_decision_extra(self, a):
        out = _extra(self, a)
        return {"batch": dict(out["batch"], index=out["batch"]["index"] + 1)}

    ccp_variants.BatchLogic.get_decision_extra = get_decision_extra
elif MODE == "search_done_lies":
    def action_broadcast_search_done(self):
        self.roster[self.id] = (self.step_no, self.position)
        found = sum(1 for k in self.known if self.rect.contains((k[0], k[1]))) + 1
        self._send("search_done", {"step": self.step_no, "position": list(self.position), "found": found})

    player.CCPAgentPlayer.action_broadcast_search_done = action_broadcast_search_done
elif MODE == "hcp_manhattan":
    def manhattan(offers, location, need, moves=8):
        ranked = sorted((abs(p[0] - location[0]) + abs(p[1] - location[1]), a) for a, p in offers)
        return sorted(a for _, a in ranked[:need]), sorted(a for _, a in ranked[need:])

    player.compute_partner_selection = manhattan
elif MODE == "hcp_offer_lowest_id":
    player.compute_offer_choice = lambda held: min(held) if held else None
elif MODE == "hcp_never_abandons":
    player.HCPAgentPlayer.event_outranked = lambda self: False
elif MODE == "hcp_finishes_early":
    player.HCPAgentPlayer.event_motion_task_done = lambda self: True
elif MODE == "hcp_returns_to_waypoint":
    right_move = player.HCPAgentPlayer._move

    def _move(self):
        if self.modules["motion"] == "RETURNING" and self.waypoint < len(self.path):
            return list(self.path[self.waypoint])
        return right_move(self)

    player.HCPAgentPlayer._move = _move
elif MODE == "hcp_search_done_with_position":
    def action_broadcast_search_done(self):
        self.search_end = self.step_no
        self.found_counts[self.id] = self.found
        self._send("search_done", {"step": self.step_no, "position": list(self.position), "found": self.found})

    player.HCPAgentPlayer.action_broadcast_search_done = action_broadcast_search_done
elif MODE == "hcp_offer_broadcast":
    right_send_to = player.HCPAgentPlayer._send_to

    def _send_to(self, kind, payload, to):
        if kind == "offer":
            return self._send(kind, payload)
        return right_send_to(self, kind, payload, to)

    player.HCPAgentPlayer._send_to = _send_to
elif MODE == "hcp_release_current_attempt":
    right_send_to = player.HCPAgentPlayer._send_to

    def _send_to(self, kind, payload, to):
        if kind == "release" and self.request is not None:
            payload = dict(payload, attempt=self.request["attempt"])
        return right_send_to(self, kind, payload, to)

    player.HCPAgentPlayer._send_to = _send_to
elif MODE == "hcp_senses_while_helping":
    def step(self, req):
        self._observe(req)
        self.sensed = sorted(k for k in (tuple(s["object"]) for s in req["sensed"])
                             if k not in self.found_keys and self.rect.contains((k[0], k[1]))
                             and player.is_sensed(self.position, (k[0], k[1]), self.r))
        for msg in req["inbox"]:
            self._file(msg)
        for module in ("search", "motion", "comm"):
            self._run_module(module)
        return self._reply()

    player.HCPAgentPlayer.step = step
    player.HCPAgentPlayer.guard_is_sweeping = lambda self: True
elif MODE == "world_ignored":
    from ostlab.harness import run_level, serve as serve_module

    defaults = {"moves", "start", "sweep"}
    player.get_world_options = lambda world: (8, "base", "long")
    player.get_start_cell = lambda world, path: tuple(world["base"])
    right_parse = serve_module.parse_problem
    serve_module.parse_problem = lambda data: right_parse({k: v for k, v in data.items() if k != "moves"})
    right_write = run_level.write_reference_trace
    run_level.write_reference_trace = lambda scenario, options, path: right_write(
        {k: v for k, v in scenario.items() if k not in defaults}, options, path)
else:
    sys.exit(f"unknown mode {MODE}")

sys.exit(serve())
