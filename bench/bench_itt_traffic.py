"""ITT with non-cooperative traffic (issue 15, item 6): closed and open loop of ch. 7 scenarios side by side.

    python bench/bench_itt_traffic.py scenarios/ch7_itt.toml scenarios/ch7_itt_traffic.toml

One line per scenario and mode: non-performance, requests delivered, ν/τ limit steps, separation
breaches among the AGVs, recoveries, traffic collisions, least distance to traffic, the encounter
with the least margin over its domain, encounters and how many were judged compliant, control step
times (wall clock, the whole step of the ITT loop). The schedule is solved once per scenario.
"""

import sys, time, numpy as np
from waterborne.scenario import load_scenario
from waterborne.schedule import solve_milp
from waterborne.sim.itt import run_itt, itt_metrics, itt_instance
from waterborne.sim.encounters import evaluate_encounters
for path in sys.argv[1:]:
    scn = load_scenario(path)
    inst, prof = itt_instance(scn, None)
    initial = solve_milp(inst)
    for mode in ("closed", "open"):
        t0 = time.time()
        out = run_itt(scn, mode, initial=initial, instance=inst, profiles=prof, controller="dppf-ata-fast")
        m = itt_metrics(out)
        recs = evaluate_encounters(out.sim) if scn.traffic.vessels else []
        st = np.array(out.sim.step_times_ms)
        worst = min(recs, key=lambda r: r.least_distance_m - r.domain_m) if recs else None
        print(f"{scn.name} {mode}: NP {100*m['non_performance_rate']:.2f} % delivered {m['requests_delivered']}/{len(scn.requests)} "
              f"limit {sum(int(v['constraint_violations']) for v in m['vessels'].values())} breaches {m['separation_breaches']} "
              f"recoveries {m['recoveries']} traffic collisions {m.get('traffic_collisions')} least {m.get('min_traffic_distance_m')} "
              f"worst margin {None if worst is None else (worst.own, worst.traffic, round(worst.least_distance_m,1), worst.domain_m)} "
              f"encounters {len(recs)} compliant {sum(r.compliant for r in recs)} step ms median {np.median(st):.1f} p99 {np.percentile(st,99):.1f} max {st.max():.0f} wall {time.time()-t0:.1f}s", flush=True)
