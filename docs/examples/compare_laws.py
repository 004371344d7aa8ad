"""Compare the corrected formation law with the paper's, on both paper scenarios, from Python.

    python docs/examples/compare_laws.py        # about 10 s; writes nothing but plots/

The figures are those of docs/results.md "The paper's law as printed".
"""

import dfcoa_net as dn

for name in ("scenario1", "scenario2"):
    for law in ("corrected", "paper"):
        res = dn.simulate(dn.load_scenario(name, **{"controller.law": law}))
        m = res.metrics
        t = m["time_to_goal_formation_s"]
        print(f"{name} {law:9s}  FCE RMS {m['fce_rms_m']:.3f} m  stability "
              f"{m['stability_pct']:5.1f} %  formation at the goal: "
              f"{'never' if t is None else f'{t:.1f} s'}  verdict "
              f"{'PASS' if res.rc == 0 else 'FAIL'}")
    # the per-tick series behind the figures, and the run's plots
    fce = res.series["e_c"]
    print(f"  worst FCE {fce.max():.2f} m at t = {res.series['t_s'][fce.argmax()]:.1f} s")
    res.plot(f"plots/{name}-paper-law")
