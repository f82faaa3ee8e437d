"""The carried error estimate against RK4 on the scenes beside this file
(the README's table): `python table.py [OUT_DIR]` with `unspool` on the
PATH (or UNSPOOL=path/to/unspool); one JSON row per scene and method on
stdout, all rows in OUT_DIR/table.json. Needs pyarrow, numpy and pandas."""
import subprocess, glob, sys, os, json, statistics, shutil
import pyarrow.parquet as pq, numpy as np
B=os.environ.get('UNSPOOL', 'unspool')
HERE=os.path.dirname(os.path.abspath(__file__))
OUT=sys.argv[1] if len(sys.argv)>1 else 'out-carried'
def run(scene, sets, tag):
    out=f'{OUT}/{os.path.basename(scene)[:-5]}/{tag}'
    shutil.rmtree(out, ignore_errors=True)
    args=[B,'run',scene,'--out',out]+sum([['--set',s] for s in sets],[])
    p=subprocess.run(args,capture_output=True,text=True)
    s=pq.read_table(f'{out}/summary.parquet').to_pylist()[0]
    ts=pq.read_table(glob.glob(f'{out}/timeseries/*.parquet')[0]).to_pandas()
    return s, ts, p.returncode
def dv_rms(a,b):
    m=a[['t','dv_deg']].merge(b[['t','dv_deg']],on='t',suffixes=('','_r')).dropna()
    return float(np.sqrt(((m.dv_deg-m.dv_deg_r)**2).mean())) if len(m) else None
rows=[]
scenes=sorted(glob.glob(f'{HERE}/s*.toml'))
for sc in scenes:
    name=os.path.basename(sc)[:-5]
    ref_sets=['integrator.method="rk4"','integrator.descent_events="exact"','run.error_estimate=false']
    r1,t1,_=run(sc, ref_sets+['integrator.step="auto"'], 'rk4')
    r2,t2,_=run(sc, ref_sets+[f'integrator.step={r1["step"]/2}'], 'rk4h')
    ref_check=dv_rms(t1,t2); ref_w=abs((r1['spin_rate_final'] or 0)-(r2['spin_rate_final'] or 0)) if r1['spin_rate_final'] is not None else None
    for m in ['sdirk2','sdirk3']:
        s,ts,_=run(sc,[f'integrator.method="{m}"','run.redo=false'],m+'-first')
        walls={'on':[], 'off':[]}
        for rep in range(3):
            for k,v in (('off','false'),('on','"auto"')):
                q,_,_=run(sc,[f'integrator.method="{m}"','run.redo=false',f'run.error_estimate={v}'],m+'-t'+k)
                walls[k].append(q['wall_s'])
        d,_,code=run(sc,[f'integrator.method="{m}"'],m+'-default')
        err_dv=dv_rms(ts,t2)
        err_w=abs(s['spin_rate_final']-r2['spin_rate_final']) if s['spin_rate_final'] is not None else None
        row=dict(scene=name,method=m,status_first=s['status'],status=d['status'],
                 dv_err=err_dv, dv_est=s['dv_err_est_deg'], w_err=err_w, w_est=s['spin_rate_final_err_est'],
                 H=s['angmom_drift_max'], H_est=s['angmom_drift_err_est'],
                 ref_dv=ref_check, ref_w=ref_w, wall_off=statistics.median(walls['off']), wall_on=statistics.median(walls['on']),
                 est=s['error_estimate'], msg=d['message'][-160:])
        rows.append(row); print(json.dumps(row), flush=True)
json.dump(rows, open(f'{OUT}/table.json','w'))
