"""The last robot's blind-sweep turns, with what it heard (docs/capture.md §5.7):
    python trace_turns.py SCENARIO TRIALS [v]      (TRIALS: comma-separated indices of the seed-1 draw)

Run from the repository root with PYTHONPATH = the tree to test. Wraps the default capture law so every step's
plan (landing offset, relayed flag, clearance, arc coordinate, kept sweep) is recorded, runs each trial alone,
and prints, for the robot that attaches last, every change of (blind / relayed / own end, direction) while it is
within 1.5 lane heights, and the count of blind-to-blind flips. With ``v``: at each blind state, what every
attached robot in range announced (verified points and gap hints, per side)."""
import sys, numpy as np
from tugswarm.core.swarm import simulate
from tugswarm.core.law_capture import CaptureLaw, safety_filter
from recorded import recorded_setup
scen, trials = sys.argv[1], [int(v) for v in sys.argv[2].split(',')]
cfg, allstarts, sim = recorded_setup(scen, max(trials) + 1)
law = CaptureLaw()
c_safe, D, lane, claim = law.spacing(cfg.field)
class Tracing:
    name = law.name
    def __init__(self): self.rec = []; self.heard = []; self.pos = []; self.att = []
    def __getattr__(self, k): return getattr(law, k)
    def announce(self, *a, **k): return law.announce(*a, **k)
    def steer(self, positions, attached, hull, params, groups=None, announcements=None, kept=None, t_s=0.0):
        p = np.asarray(positions, dtype=float).reshape(-1, 2); att = np.asarray(attached, dtype=bool).reshape(-1)
        plan = law.plan(p, att, hull, params, groups, announcements, kept, t_s)
        u = safety_filter(plan.nominal, plan.cons_robot, plan.cons_normal, plan.cons_bound, law.passes)
        u[att] = 0.0
        sweep = None if plan.kept is None else getattr(plan.kept, 'sweep', None)
        self.heard.append(announcements)
        self.pos.append(p.copy()); self.att.append(att.copy())
        self.rec.append((t_s, plan.delta.copy(), plan.relayed.copy(), plan.clearance.copy(), plan.s.copy(),
                         plan.verified_left.copy(), plan.verified_right.copy(), None if sweep is None else np.array(sweep).copy()))
        return u, plan.kept
    def velocities(self, positions, attached, hull, params, groups=None, announcements=None):
        return self.steer(positions, attached, hull, params, groups, announcements)[0]
summary = []
for tr in trials:
    flips = []
    tl = Tracing()
    res = simulate(allstarts[tr:tr+1], cfg.hull, cfg.field, tl, sim)
    at = res.attach_time_s[0]; lag = int(np.nanargmax(at))
    print(f"trial {tr}: last robot {lag} attaches at {at[lag]:.1f} s")
    prev = None
    for t, delta, relayed, e, s, vl, vr, sweep in tl.rec:
        if t > at[lag]: break
        d = delta[lag]
        if abs(d) > 1e299: kind = 'blind'
        elif relayed[lag]: kind = 'relayed'
        else: kind = 'own'
        way = np.sign(d) if abs(d) > 1e-6 else 0
        state = (kind, way)
        if e[lag] <= 1.5 * lane and state != prev:
            sw = '' if sweep is None else f" sweep={sweep[lag]}"
            print(f"  t={t:6.2f} e={e[lag]:.2f} s={s[lag]:.2f} {kind:8s} way={way:+.0f} delta={d if abs(d)<1e299 else float('nan'):.2f}{sw}")
            if kind == 'blind' and len(sys.argv) > 3:
                k = [r[0] for r in tl.rec].index(t)
                h, P_, A_ = tl.heard[k], tl.pos[k], tl.att[k]
                near = np.where((np.hypot(*(P_ - P_[lag]).T) <= cfg.field.neighbour_range) & A_)[0]
                for j in near:
                    print(f"     hears {j}: s={s[j]:.2f} ccw={'%.2f' % h.s_ccw[j] if h.ok_ccw[j] else '-'} cw={'%.2f' % h.s_cw[j] if h.ok_cw[j] else '-'} hint_ccw={'%.2f' % h.hint_ccw[j] if h.hint_ok_ccw[j] else '-'} hint_cw={'%.2f' % h.hint_cw[j] if h.hint_ok_cw[j] else '-'}")
        if e[lag] <= 1.5 * lane and prev is not None and state != prev and prev[0] == 'blind' and kind == 'blind':
            flips.append(t)
        prev = state
    print(f"  blind flips {len(flips)}")
    summary.append((tr, len(flips), at[lag]))
print('trials with blind flips of the last robot:', sum(1 for x in summary if x[1] > 0), 'of', len(summary), 'flips median', np.median([x[1] for x in summary]))
