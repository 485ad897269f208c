"""R2040: the fault campaign command (a smoke test; the real campaign is not run in CI)."""

from __future__ import annotations

import json

from ostlab.commands.faults import run_fault_campaign
from ostlab.spec.events import VERDICTS


def test_R2040_campaign_counts_add_up_and_repeat():
    a = run_fault_campaign(12, seed=3)
    assert a == run_fault_campaign(12, seed=3)  # R004: same seed, same report
    assert a["inputs"] == 12 and a["completed"] + a["lost"] == 12 and a["lost"] == 0
    assert sum(a["verdicts"].values()) == a["completed"] and set(a["verdicts"]) == set(VERDICTS)
    assert a["faults_total"] == sum(a["faults_injected"].values()) > 0
    assert sum(a["modes"].values()) == 12


def test_R2040_campaign_reports_lost_runs(monkeypatch):
    """Negative control: a run that raises is counted as lost, with its schedule, not hidden."""
    import ostlab.refimpl.engine as mod  # cmd_faults imports run_scenario when the campaign runs

    calls = {"n": 0}
    real = mod.run_scenario

    def flaky(scenario, options, sink=None):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("boom")
        return real(scenario, options, sink)

    monkeypatch.setattr(mod, "run_scenario", flaky)
    r = run_fault_campaign(4, seed=1)
    assert r["lost"] == 1 and r["completed"] == 3 and "boom" in r["lost_runs"][0]["error"]


def test_R2040_campaign_command(cli):
    r = cli("campaign", "faults", "--runs", "5", "--seed", "2")
    assert r.returncode == 0, r.stderr
    for words in ("inputs tried      5", "runs completed", "faults injected", "verdicts", "lost              0"):
        assert words in r.stdout
    j = cli("campaign", "faults", "--runs", "3", "--json")
    assert j.returncode == 0 and json.loads(j.stdout)["inputs"] == 3
    bad = cli("campaign", "faults", "--runs", "0")
    assert bad.returncode == 2 and "--runs" in bad.stderr


def test_R2040_campaign_draws_hcp_with_message_loss_and_the_timeout_scheme():
    """Issue 12: the campaign is weighted so HCP's loss handling and its timeout scheme are exercised."""
    from ostlab.commands.faults import draw_campaign_run
    import numpy as np

    rng = np.random.Generator(np.random.PCG64(0))
    drawn = [draw_campaign_run(k, rng) for k in range(60)]
    hcp = [(o, d) for _, o, d in drawn if o.protocol == "hcp"]
    assert len(hcp) >= 12  # about a third
    lossy_timeout = [1 for o, d in hcp if ("deadlock", "timeout") in o.extra and (d.get("random") or {}).get("loss")]
    assert len(lossy_timeout) >= 4
    assert all((d.get("random") or {}).get("loss", 0) >= 0.02 for _, _, d in drawn if "random" in d)
