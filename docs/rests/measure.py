"""Rest behaviour and compensation figures of cornerplan's written command (docs/rests.md).

usage: python3 measure.py CORNERPLAN_BINARY [GAP,RAMP,ITERATIONS | -] [program.nc ...]
The second argument sets CP_REST for the prototype of branch `rests` (- = the paper's
compensation). FLAGS="--machine m.json" adds planning flags. For each program it prints the
first time the command leaves its start point, the settle time of the compensated command
against the shaped one, the largest overshoot past any rest along the arrival direction, and
from `cornerplan simulate --json` the p99 contour ratio and the vibration figures.
"""
import tempfile
tmp = tempfile.mkdtemp()
import json, subprocess, sys, os, math
B = sys.argv[1]
env_extra = {}
if len(sys.argv) > 2 and sys.argv[2] != '-':
    env_extra['CP_REST'] = sys.argv[2]
extra_flags = os.environ.get('FLAGS','').split()
here = os.path.dirname(os.path.abspath(__file__))
data = os.path.join(here, '..', '..', 'data', 'paths')
paths = sys.argv[3:] or [os.path.join(data, f) for f in ('star.nc', 'pi.nc', 'mu.nc')] + [os.path.join(here, f) for f in ('zigzag.nc', 'diag.nc', 'square.nc')]
env = dict(os.environ, **env_extra)
def rows(p, extra=[]):
    subprocess.run([B, p, '-o', tmp + '/o.csv', '--report', tmp + '/r.json', '-q'] + extra_flags + extra, env=env, check=True)
    R = [list(map(float, l.split(','))) for l in open(tmp + '/o.csv').read().split('\n')[1:] if l]
    return R, json.load(open(tmp + '/r.json'))
for p in paths:
    R, rep = rows(p)
    U, _ = rows(p, ['--shaper', 'none'])
    S, _ = rows(p, ['--no-compensation'])
    T = 0.001
    # creep: earliest time the command leaves the start point by >1e-6 mm
    st = R[0][1:3]
    first_move = next(r[0] for r in R if math.hypot(r[1]-st[0], r[2]-st[1]) > 1e-6)
    # settle: last time |row - end| > 1um; compare with shaped
    def settle(X):
        en = X[-1][1:3]
        return max(r[0] for r in X if math.hypot(r[1]-en[0], r[2]-en[1]) > 1e-3)
    # overshoot at every stop: direction of arrival from the unshaped profile
    def pt(r): return (r[1], r[2], r[3] if len(r) > 3 else 0.0)
    def sub(a,b): return tuple(x-y for x,y in zip(a,b))
    def nrm(a): return math.sqrt(sum(x*x for x in a))
    ui = {round(r[0]/T): r for r in U}
    ri = {round(r[0]/T): r for r in R}
    worst = 0.0; where=None
    last = round(R[-1][0]/T)
    for s in rep['stops']:
        n = s['sample']
        P = pt(ui.get(n) or U[-1])
        k = n - 1
        while k in ui and nrm(sub(pt(ui[k]), P)) < 1e-3: k -= 1
        if k not in ui: continue
        d = sub(P, pt(ui[k])); L = nrm(d); d = tuple(x/L for x in d)
        m = n
        while m in ui and nrm(sub(pt(ui[m]), P)) < 1e-3: m += 1
        hi = last if m not in ui else m
        for j in range(n, hi + 1):
            if j in ri and nrm(sub(pt(ri[j]), P)) < 0.5:
                proj = sum(a*b for a,b in zip(sub(pt(ri[j]), P), d))
                if proj > worst: worst = proj; where = (os.path.basename(p), s['line'], j)
    print(f"{os.path.basename(p):10s} first_move {first_move*1000:8.1f} ms  settle comp-shaped {1000*(settle(R)-settle(S)):7.1f} ms  overshoot {worst*1000:7.2f} um  stops {len(rep['stops'])} {where if worst>0 else ''} {[ (x['line'],x['reason'],x['sample']) for x in rep['stops']]}")
    sim = json.loads(subprocess.run([B, 'simulate', p, '--json'] + extra_flags, env=env, capture_output=True, check=True).stdout)
    v = {x['variant']: x for x in sim['variants']}
    ratio = v['compensated']['contour_command']['p99_mm'] / v['shaped']['contour_command']['p99_mm']
    out = f"    p99 contour comp/shaped {ratio:.3f}"
    for ax in sim['axes']:
        av = {x['variant']: x for x in ax['variants']}
        out += f"  {ax['axis']}: peak comp-shaped {av['compensated']['resonance_reduction_db']-av['shaped']['resonance_reduction_db']:+.2f} dB band {av['compensated']['band_reduction_db']-av['shaped']['band_reduction_db']:+.2f} dB resid {av['compensated']['residual_at_settle_db']:.1f}/{av['shaped']['residual_at_settle_db']:.1f} dB"
        dd = {x['variant']: x for x in ax['distortion']}
        out += f" dist {dd['shaped']['rms_mm']*1000:.1f}->{dd['compensated']['rms_mm']*1000:.1f}um"
    print(out)
