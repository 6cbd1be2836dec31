"""What a campaign found: stable and pass fractions with Wilson intervals, metric percentiles, the worst
draws, the parameters that drive failure, and the plots."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from scipy.stats import rankdata

from fcstack.campaign.engine import METRIC_COLUMNS, fly_draws
from fcstack.campaign.folder import read_tracks
from fcstack.campaign.spec import CampaignSpec
from fcstack.plots.data import figure_class
from fcstack.trajectory import make_reference

Z95 = 1.959963984540054
PERCENTILES = (5, 50, 95, 99)
WORST = 5


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def _fraction(flags: np.ndarray) -> dict:
    k, n = int(flags.sum()), len(flags)
    lo, hi = wilson(k, n)
    return {"count": k, "of": n, "fraction": k / n if n else math.nan, "ci95": [lo, hi]}


def drivers(cols: dict, params: list[str], target: np.ndarray) -> list[dict]:
    """Spearman rank correlation of each parameter with ``target`` (1 = failed), strongest first, with the
    failure fraction in the parameter's lowest and highest quartiles."""
    out = []
    t = target.astype(float)
    if t.std() == 0.0:
        return out
    rt = rankdata(t)
    for name in params:
        x = cols[name]
        if np.std(x) == 0.0:
            continue
        rho = float(np.corrcoef(rankdata(x), rt)[0, 1])
        q1, q3 = np.quantile(x, [0.25, 0.75])
        out.append({"parameter": name, "spearman_rho": rho,
                    "failed_in_lowest_quarter": float(t[x <= q1].mean()),
                    "failed_in_highest_quarter": float(t[x >= q3].mean())})
    return sorted(out, key=lambda d: -abs(d["spearman_rho"]))


def summarize(spec: CampaignSpec, cols: dict) -> dict:
    n = len(cols.get("index", ()))
    params = spec.parameter_names
    s = {"campaign": spec.name, "source": spec.label, "draws": spec.draws, "completed": n, "seed": spec.seed,
         "duration_s": spec.duration_s, "structure": spec.structure, "gains": spec.gains.name,
         "criteria": {k: getattr(spec.criteria, k) for k in spec.criteria.__dataclass_fields__}}
    if n == 0:
        return s
    stable, passed = cols["stable"].astype(bool), cols["passed"].astype(bool)
    s["stable"] = _fraction(stable)
    s["passed"] = _fraction(passed)
    s["nonfinite"] = int(cols["nonfinite"].sum())
    pct = {}
    for m in METRIC_COLUMNS:
        v = cols[m][np.isfinite(cols[m])]
        if len(v):
            pct[m] = {f"p{p}": float(np.percentile(v, p)) for p in PERCENTILES} | {"max": float(v.max())}
    s["percentiles"] = pct
    # worst: the diverged first, each group by the largest position error
    key = np.where(stable, 0.0, 1e6) + np.nan_to_num(cols["pos_err_max_m"], nan=1e5, posinf=1e5)
    worst = np.argsort(-key, kind="stable")[:WORST]
    s["worst"] = [{"index": int(cols["index"][i]), "stable": bool(stable[i]), "passed": bool(passed[i]),
                   **{m: float(cols[m][i]) for m in ("pos_err_max_m", "xi_max", "saturated_fraction", "diverged_at_s")},
                   "params": {p: float(cols[p][i]) for p in params}} for i in worst]
    s["drivers_of_divergence"] = drivers(cols, params, ~stable)[:8]
    s["drivers_of_failure"] = drivers(cols, params, ~passed)[:8]
    return s


def _g(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_summary(s: dict) -> str:
    lines = [f"campaign {s['campaign']} ({s['source']}): {s['completed']}/{s['draws']} draws of {s['duration_s']:g} s, "
             f"seed {s['seed']}, gains {s['gains']}, {s['structure']} structure"]
    if not s["completed"]:
        return "\n".join(lines + ["  no draws finished"])
    for k in ("stable", "passed"):
        f = s[k]
        lines.append(f"  {k:<7} {f['count']}/{f['of']} = {100 * f['fraction']:.1f} % "
                     f"(95 % CI {100 * f['ci95'][0]:.1f}-{100 * f['ci95'][1]:.1f} %)")
    lines.append("  metric                 " + "".join(f"{k:>10}" for k in ("p5", "p50", "p95", "p99", "max")))
    for m, p in s["percentiles"].items():
        lines.append(f"  {m:<22} " + "".join(f"{_g(p[k]):>10}" for k in ("p5", "p50", "p95", "p99", "max")))
    lines.append("  worst draws (fcstack campaign rerun OUT INDEX --log FILE flies one again):")
    for w in s["worst"]:
        state = "stable" if w["stable"] else f"diverged at {w['diverged_at_s']:.2f} s"
        lines.append(f"    #{w['index']:<6} {state:<22} pos_err_max {w['pos_err_max_m']:.3g} m, xi_max "
                     f"{w['xi_max']:.3g}, saturated {100 * w['saturated_fraction']:.1f} %")
    for key, what in (("drivers_of_divergence", "divergence"), ("drivers_of_failure", "failure")):
        if s.get(key):
            lines.append(f"  what drives {what} (Spearman rho; failed fraction in the lowest / highest quarter):")
            for d in s[key][:5]:
                lines.append(f"    {d['parameter']:<32} {d['spearman_rho']:+.2f}   "
                             f"{100 * d['failed_in_lowest_quarter']:.0f} % / {100 * d['failed_in_highest_quarter']:.0f} %")
    return "\n".join(lines)


def plot_campaign(spec: CampaignSpec, cols: dict, summary: dict, outdir: Path, folder: Path | None = None) -> list[Path]:
    """Histograms of the metrics, each metric against each dispersed parameter, the worst trajectories.

    Drawn on ``matplotlib.figure.Figure`` objects (no pyplot state); ``PlotError`` without matplotlib."""
    figure = figure_class()
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    stable = cols["stable"].astype(bool)
    metrics = ("pos_err_max_m", "pos_err_rms_m", "xi_max", "saturated_fraction", "vel_err_rms_m_s", "flown_s")
    fig = figure(figsize=(13, 7))
    axes = fig.subplots(2, 3)
    for ax, m in zip(axes.flat, metrics):
        v = cols[m]
        for mask, label, color in ((stable, "stable", "tab:blue"), (~stable, "diverged", "tab:red")):
            x = v[mask & np.isfinite(v)]
            if len(x):
                ax.hist(x, bins=30, alpha=0.7, label=f"{label} ({mask.sum()})", color=color)
        ax.set_xlabel(m)
        ax.legend(fontsize=7)
    fig.suptitle(f"{spec.name}: {len(stable)} draws")
    fig.tight_layout()
    paths.append(outdir / "histograms.png")
    fig.savefig(paths[-1], dpi=90)
    params = spec.parameter_names
    for m in ("pos_err_max_m", "xi_max"):
        if not params:
            break
        ncol = 4
        nrow = math.ceil(len(params) / ncol)
        fig = figure(figsize=(14, 3 * nrow))
        axes = fig.subplots(nrow, ncol, squeeze=False)
        for ax, p in zip(axes.flat, params):
            ax.scatter(cols[p][stable], cols[m][stable], s=6, c="tab:blue", label="stable")
            ax.scatter(cols[p][~stable], np.nan_to_num(cols[m][~stable], posinf=np.nan), s=10, c="tab:red",
                       marker="x", label="diverged")
            ax.set_xlabel(p, fontsize=8)
            ax.set_ylabel(m, fontsize=8)
        for ax in list(axes.flat)[len(params):]:
            ax.set_visible(False)
        axes.flat[0].legend(fontsize=7)
        fig.tight_layout()
        paths.append(outdir / f"{m}-vs-parameters.png")
        fig.savefig(paths[-1], dpi=80)
    worst = [w["index"] for w in summary.get("worst", [])]
    if worst:
        tr = read_tracks(folder, worst) if folder is not None else None
        if tr is None:  # tracks not stored (an older folder): fly them again
            _, b = fly_draws(spec, worst, record=True, record_every=50)
            tr = {"t": b.t, "ref_pos": b.ref_pos, "pos": b.pos, "moving": b.moving}
        tr = SimpleNamespace(**tr)
        fig = figure(figsize=(13, 5.5))
        a1, a2 = fig.subplots(1, 2)
        reference = make_reference(spec.scenario.trajectory)
        ref = np.array([reference(t).pos_ned_m for t in np.arange(0.0, spec.duration_s, 0.1)])
        a1.plot(ref[:, 1], ref[:, 0], "k--", lw=1.5, label="reference")
        for j, idx in enumerate(worst):
            mv = tr.moving[:, j]
            a1.plot(tr.pos[mv, 1, j], tr.pos[mv, 0, j], lw=1, label=f"#{idx}")
            err = np.sqrt(((tr.pos[:, :, j] - tr.ref_pos) ** 2).sum(axis=1))
            a2.plot(tr.t[mv], err[mv], lw=1, label=f"#{idx}")
        a1.set_xlabel("east (m)")
        a1.set_ylabel("north (m)")
        a1.set_aspect("equal", adjustable="datalim")
        a1.legend(fontsize=7)
        a2.set_xlabel("t (s)")
        a2.set_ylabel("position error (m)")
        a2.set_yscale("log")
        fig.suptitle(f"{spec.name}: the {len(worst)} worst draws over the reference")
        fig.tight_layout()
        paths.append(outdir / "worst-trajectories.png")
        fig.savefig(paths[-1], dpi=90)
    return paths
