"""What contact costs per step: the engine's free-air step against an object between the jaws.

    python benchmarks/contact_step.py [--repeat N]

On the paper's gripper (reduced model, 1 ms steps) it prints the median cost [us] of one
step: the engine simulator alone (the baseline), the contact simulator with no object, with
a bead placed but apart from the jaws (each step cleared by the bound), and holding a glass
bead and a soft cell at rest (the grip's piece stepped in closed form), with the ratio to
the baseline; and, for a bead the jaws close on, the events and the wall time of the impact
(tens of thousands of Hertz grid crossings as the bead rings between the jaws). Medians:
the machines are shared and noisy.
"""

from __future__ import annotations

import argparse
import time

from sim_tick import median_us


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=2000)
    args = ap.parse_args()
    from flexgripper.contact import ContactSimulator, parse_object
    from flexgripper.dynamics import Engine
    from flexgripper.mechanism import load_model
    from flexgripper.paths import config_path

    model = load_model(config_path("gripper.yaml"))
    spec = model.spec
    eng = Engine.build(model)
    dt = 1e-3

    def contact_sim():
        return ContactSimulator(eng.new(), spec.jaws, spec.material, spec.plate_thickness)

    plain = eng.new()
    plain.set_force([0.06])
    base = median_us(lambda: plain.step(dt), args.repeat)
    rows = [("engine simulator (free air)", base)]
    empty = contact_sim()
    empty.set_force([0.06])
    rows.append(("contact simulator, no object", median_us(lambda: empty.step(dt),
                                                           args.repeat)))
    apart = contact_sim()
    apart.set_force([0.06])
    for _ in range(300):
        apart.step(dt)
    apart.place(parse_object("bead"))
    rows.append(("bead placed, jaws apart", median_us(lambda: apart.step(dt), args.repeat)))
    impact = {}
    for name, f_hold in (("bead", 0.0197), ("cell", 0.03)):
        cs = contact_sim()
        cs.set_force([0.06])
        for _ in range(300):
            cs.step(dt)
        cs.place(parse_object(name))
        e0, t0 = cs.events, time.perf_counter()
        for k in range(200):                      # close slowly onto it, then hold
            cs.set_force([0.06 + (f_hold - 0.06) * min(1.0, k / 150)])
            cs.step(dt)
        impact[name] = (cs.events - e0, time.perf_counter() - t0)
        for _ in range(300):
            cs.step(dt)
        st = cs.contact_state()
        rows.append((f"holding the {name} ({st.grip_force * 1e6:.3g} uN)",
                     median_us(lambda: cs.step(dt), args.repeat)))
    print(f"one 1 ms step of the reduced model ({eng.size} modes), median of "
          f"{args.repeat} [us]:")
    for label, us in rows:
        print(f"  {label:34s} {us:8.2f} us   x{us / base:6.2f}")
    for name, (events, wall) in impact.items():
        print(f"closing on the {name} over 200 ms: {events} contact events, {wall:.2f} s wall "
              f"({0.2 / wall:.3g} x real time)")


if __name__ == "__main__":
    main()
