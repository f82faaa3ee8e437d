# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The paper's heliogyro from a notebook: Fig. IV.2
#
# The paper's two-blade heliogyro (section IV, Table IV.1): a 5 m blade paid
# out from a bobbin of radius 1 cm at 3.5 rad/s, from a body of inertia
# 0.004 kg·m² spinning at 6 rad/s. The scenario sweeps the node count
# n ∈ {20, 40} and the damping d over seven decades at c = 1e7 N/m. Fig. IV.2
# is the spin rate Ω(t) against the rigid-blade law Ω₁₈ of MODEL.md (18):
# the spin falls from 6 rad/s to about 0.26 rad/s as the blades take the
# angular momentum, and the lumped thread follows the rigid law to within
# about 2e-3.
#
# Open it as a notebook with `jupytext --to notebook examples/paper-heliogyro.py`,
# or run it as it is: `python examples/paper-heliogyro.py` (from the
# repository root, with the package installed: `pip install ./python`).

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt
import polars as pl

import unspool

# the repository: above this file, or above the notebook's working directory
HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
ROOT = next(p for p in [HERE, *HERE.parents] if (p / "scenarios").is_dir())
OUT = Path(os.environ.get("UNSPOOL_EXAMPLE_OUT", ROOT / "out" / "paper-heliogyro-notebook"))

# %% [markdown]
# ## The sweep
#
# `integrator.method = "auto"` runs each point with the implicit method
# (sdirk2) at the default accuracy, or with RK4 where RK4 would be cheaper:
# the 14 runs take a few seconds here, against minutes with RK4's stable step
# at c = 1e7. The runs compute on every core with the GIL released; a second
# execution of this cell finds them done and only reads them back.

# %%
scenario = ROOT / "scenarios" / "paper-heliogyro.toml"
print(unspool.check(scenario)["runs"], "runs")
res = unspool.run(scenario, set={"integrator.method": "auto"}, out=OUT, progress=True)
res

# %%
summary = res.summary.select(
    "run_id", "nodes", "damping", "method_run", "dv_mean_deg", "spin_rate_final", "spin_rate_rel_err"
)
summary

# %% [markdown]
# ## Fig. IV.2: Ω(t) against (18)
#
# The runs at d = 1e-3 N·s/m (the damping hardly shows in Ω): the spin rate of
# each, the rigid-blade law dashed over it, and below, the relative residual
# (Ω − Ω₁₈)/Ω₁₈.

# %%
chosen = summary.filter(pl.col("damping") == 1e-3).sort("nodes")
series = res.timeseries(chosen["run_id"].to_list()).join(
    chosen.select("run_id", "nodes"), on="run_id"
)
fig, (top, bottom) = plt.subplots(
    2, 1, sharex=True, figsize=(8, 6), gridspec_kw={"height_ratios": [2, 1]}
)
for (nodes,), run in series.group_by(["nodes"], maintain_order=True):
    t, omega, omega18 = run["t"], run["spin_rate"], run["spin_rate_eq18"]
    (line,) = top.plot(t, omega, label=f"n = {nodes}")
    top.plot(t, omega18, "--", color=line.get_color(), alpha=0.7)
    bottom.plot(t, (omega - omega18) / omega18, color=line.get_color())
top.plot([], [], "k--", label="(18), rigid blades")
top.set_ylabel("Ω [rad/s]")
top.set_title("paper-heliogyro, d = 1e-3 N·s/m: the spin rate against (18)")
top.legend()
bottom.set_ylabel("(Ω − Ω₁₈)/Ω₁₈")
bottom.set_xlabel("t [s]")
fig.tight_layout()
figure = OUT / "fig-iv2-spin-rate.png"
fig.savefig(figure, dpi=110)
print(figure)

# %% [markdown]
# ## With pandas
#
# Every table is a polars DataFrame; `.to_pandas()` gives pandas (with the
# `pandas` extra: `pip install "./python[pandas]"`).

# %%
final = series.group_by("nodes").agg(pl.col("spin_rate").last(), pl.col("t").max()).sort("nodes")
final
