"""Deliberately wrong implementations: ostlab's server with one rule broken.

Usage: ``python wrong.py MODE`` with MODE one of
``tie_reversed`` (R705: among equally cheap agents the *highest* ids are assigned),
``carry_off_by_one`` (R705: finish = M_p + dist(l_p, d_p) + 1),
``skips_waiting`` (R803: an agent lifts its object as soon as it reaches it, without waiting),
``coordinator_late`` (R1413: the coordinator applies each result one step late),
``batch_early`` (R1421: a ccp-batch agent starts a batch when K - 1 objects wait),
``search_done_lies`` (R501: a search_done message claims one find more than the agent made),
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
elif MODE == "search_done_lies":
    def action_broadcast_search_done(self):
        self.roster[self.id] = (self.step_no, self.position)
        found = sum(1 for k in self.known if self.rect.contains((k[0], k[1]))) + 1
        self._send("search_done", {"step": self.step_no, "position": list(self.position), "found": found})

    player.CCPAgentPlayer.action_broadcast_search_done = action_broadcast_search_done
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
