"""Write a campaign's figures and tables into the docs (docs/campaigns.md).

    python -m studies.campaign_report results/coef-1000 --first 200 \
        --docs docs/campaigns.md --assets docs/campaigns

Reads the campaign folder of `python -m orchestrator sweep` (studies/sweep.py;
it may still be running, or have stopped part-way: the table holds every
finished sample) and writes, for the samples 0..first-1 and for all finished
samples:

- ASSETS/<name>-<n>.csv: every sample's row (status, schedule and step, draws,
  both bounds on the commanded Phi and the applied Phi's margin, the steps where
  v1's rule acted, choke, final V, settling time);
  the multipliers are not copied (campaign.json's seed and names redraw them:
  studies.sweep.draw_vehicle);
- ASSETS/<name>-<n>-envelope.png: the envelope figure (sweep.envelope_figure);
- the summary tables between the markers <!-- campaign:NAME:begin/end --> of
  the docs file: counts, the smallest margins, the samples that reach a
  bound, and which multipliers the lower bound follows (the correlation of
  each k_<name> with min Phi_cmd - Phi_0).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from hypersonic.scenario import SEED

from .campaign_table import CampaignTable
from .sweep import Campaign, envelope_figure

ROW_COLUMNS = ("sample", "status", "algorithm", "step", "draws", "inside_theta",
               "min_phi_margin", "min_phi_cmd_above_phi0", "min_phi_cmd_margin",
               "steps_phi_cmd_below_phi0", "steps_phi_cmd_above_phi_ch",
               "steps_v1_scaled_guidance", "steps_v1_scaled_controller", "choked", "final_V",
               "settling_time", "error")   # those a campaign has (older ones lack some)


def subset_summary(rows, v_final: float) -> dict:
    """The acceptance figures of a set of rows."""
    ok = rows[rows["status"] == "ok"]
    low = ok[ok["steps_phi_cmd_below_phi0"] > 0]
    high = ok[ok["steps_phi_cmd_above_phi_ch"] > 0]
    return {
        "samples": int(len(rows)), "failed": int((rows["status"] != "ok").sum()),
        "choked": int(rows["choked"].astype(bool).sum()),
        "redrawn": int((rows["draws"] > 1).sum()), "draws_total": int(rows["draws"].sum()),
        "min_phi_margin": float(ok["min_phi_margin"].min()),
        "min_phi_cmd_margin": float(ok["min_phi_cmd_margin"].min()),
        "min_phi_cmd_above_phi0": float(ok["min_phi_cmd_above_phi0"].min()),
        "median_phi_cmd_above_phi0": float(ok["min_phi_cmd_above_phi0"].median()),
        "reach_phi0": int(len(low)), "reach_phi_ch": int(len(high)),
        "steps_below_phi0_max": int(ok["steps_phi_cmd_below_phi0"].max()),
        "max_abs_final_V_error": float((ok["final_V"] - v_final).abs().max()),
        "settling_time_median": float(ok["settling_time"].median()),
        # how often v1's sampled-data step rule acts (docs/guidance.md, 6b): campaigns
        # from before the rule's counters have no such columns
        **{f"rule_{side}_{what}": int(f(ok[column]))
           for side in ("controller", "guidance")
           if (column := f"steps_v1_scaled_{side}") in ok
           for what, f in (("samples", lambda c: (c > 0).sum()), ("steps", lambda c: c.sum()),
                           ("max", lambda c: c.max()))},
    }


def drivers(rows, names, top: int = 8):
    """[(k_<name>, correlation with min_phi_cmd_above_phi0)], largest |r| first."""
    ok = rows[rows["status"] == "ok"]
    y = ok["min_phi_cmd_above_phi0"].to_numpy()
    out = []
    for name in names:
        x = ok[f"k_{name}"].to_numpy()
        if len(x) > 2 and np.std(x) > 0 and np.std(y) > 0:
            out.append((f"k_{name}", float(np.corrcoef(x, y)[0, 1])))
    return sorted(out, key=lambda p: -abs(p[1]))[:top]


def markdown(label: str, s: dict, rows, names, figure: str, csv: str, campaign: dict) -> str:
    what = (f"{len(campaign['coefficients'])} coefficients each on its own"
            if campaign["coefficients"] else "") + \
        (f" and {len(campaign['groups'])} groups" if campaign["groups"] else "")
    lines = [f"**{label}**: {s['samples']} samples, seed {campaign['seed']}, level "
             f"{campaign['level']:g} ({what.strip()}), "
             f"{'guided' if campaign['guided'] else 'fixed kappa'}, {campaign['stop']:g} s climbs, "
             f"{campaign.get('algorithm', 'gauss-seidel')}, step "
             f"{campaign.get('step') or SEED.step:g} s. "
             f"Every sample's row: [{Path(csv).name}]({csv}); envelope: "
             f"[{Path(figure).name}]({figure}).", "",
             "| figure | value | acceptance |", "|---|---|---|",
             f"| failed samples | {s['failed']} | 0 |",
             f"| choked | {s['choked']} | 0 |",
             f"| min over samples of min(Phi_ch - Phi) | {s['min_phi_margin']:.4f} | > 0 |",
             f"| min over samples of min(Phi_ch - Phi_cmd) | {s['min_phi_cmd_margin']:.4f} | > 0 |",
             f"| samples with min(Phi_cmd - Phi_0) <= 0 | {s['reach_phi0']} | 0 |",
             f"| min over samples of min(Phi_cmd - Phi_0) | {s['min_phi_cmd_above_phi0']:.4f} | > 0 |",
             f"| median over samples of min(Phi_cmd - Phi_0) | {s['median_phi_cmd_above_phi0']:.4f} | |",
             f"| largest count of steps at or below Phi_0 in a sample | {s['steps_below_phi0_max']} | 0 |",
             f"| samples with Phi_cmd >= Phi_ch at some step | {s['reach_phi_ch']} | 0 |",
             f"| samples redrawn into Theta (draws in all) | {s['redrawn']} ({s['draws_total']}) | |",
             f"| largest abs(V(T) - V_final) [ft/s] | {s['max_abs_final_V_error']:.3f} | |",
             f"| median settling time [s] | {s['settling_time_median']:.1f} | |"]
    for side in ("controller", "guidance"):
        if f"rule_{side}_samples" in s:
            lines.append(f"| v1's step rule in the {side}: samples where it acts, steps in all "
                         f"(most in a sample) | {s[f'rule_{side}_samples']}, "
                         f"{s[f'rule_{side}_steps']} ({s[f'rule_{side}_max']}) | |")
    lines.append("")
    if s["reach_phi0"]:
        low = rows[(rows["status"] == "ok") & (rows["steps_phi_cmd_below_phi0"] > 0)]
        low = low.sort_values("min_phi_cmd_above_phi0")
        shown = ", ".join(f"{int(r.sample)} ({r.min_phi_cmd_above_phi0:.4f})"
                          for r in low.head(12).itertuples())
        more = f" and {len(low) - 12} more" if len(low) > 12 else ""
        lines += [f"Samples whose commanded Phi reaches Phi_0 (min Phi_cmd - Phi_0), worst "
                  f"first: {shown}{more}.", ""]
    d = drivers(rows, names)
    if d:
        lines += ["Correlation of each multiplier with min(Phi_cmd - Phi_0) over the samples "
                  "(the largest):", "",
                  "| multiplier | r |", "|---|---|"]
        lines += [f"| {k} | {r:+.3f} |" for k, r in d]
        lines.append("")
    return "\n".join(lines)


def replace_between(text: str, name: str, body: str) -> str:
    begin, end = f"<!-- campaign:{name}:begin -->", f"<!-- campaign:{name}:end -->"
    block = f"{begin}\n{body}\n{end}"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        return head + block + rest.split(end, 1)[1]
    return text.rstrip("\n") + "\n\n" + block + "\n"


def write(campaign_dir: Path, docs: Path, assets: Path, first: int | None, name: str) -> dict:
    campaign = json.loads((campaign_dir / "campaign.json").read_text())
    c = Campaign(**{**campaign, "groups": tuple(campaign["groups"]),
                    "coefficients": tuple(campaign["coefficients"])})
    table = CampaignTable(campaign_dir)
    rows = table.read().sort_values("sample").reset_index(drop=True)
    if rows.empty:
        raise ValueError(f"{campaign_dir} has no finished sample")
    assets.mkdir(parents=True, exist_ok=True)
    text = docs.read_text() if docs.is_file() else "# Campaigns\n"
    summaries = {}
    subsets = []
    if first is not None:
        sub = rows[rows["sample"] < first]
        complete = len(sub) == first
        subsets.append((f"{name}-{first}", sub, first,
                        f"Samples 0-{first - 1}" + ("" if complete else
                                                    f" ({len(sub)} of {first} finished)")))
    subsets.append((f"{name}-all", rows, None,
                    f"All finished samples ({len(rows)}, of the campaign's samples 0-"
                    f"{int(rows['sample'].max())})"))
    rel = assets.relative_to(docs.parent) if assets.is_relative_to(docs.parent) else assets
    for key, sub, limit, label in subsets:
        csv = assets / f"{key}.csv"
        sub[[col for col in ROW_COLUMNS if col in sub]].to_csv(csv, index=False,
                                                               float_format="%.6g")
        fig = envelope_figure(table, assets / f"{key}-envelope.png", c, first=limit)
        s = subset_summary(sub, c.v_final)
        summaries[key] = s
        text = replace_between(text, key, markdown(
            label, s, sub, c.names, f"{rel}/{Path(fig).name}" if fig else "(none)",
            f"{rel}/{csv.name}", campaign))
    docs.write_text(text)
    return summaries


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("campaign", type=Path, help="campaign folder of `python -m orchestrator sweep`")
    p.add_argument("--first", type=int, default=None,
                   help="also report the samples 0..FIRST-1 on their own")
    p.add_argument("--docs", type=Path, default=Path("docs") / "campaigns.md",
                   help="markdown file whose campaign blocks are rewritten (docs/campaigns.md)")
    p.add_argument("--assets", type=Path, default=Path("docs") / "campaigns",
                   help="folder of the tables and figures it links (docs/campaigns)")
    p.add_argument("--name", default="coef", help="prefix of the files and markers (coef)")
    args = p.parse_args(argv)
    try:
        summaries = write(args.campaign, args.docs, args.assets, args.first, args.name)
    except (OSError, ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(json.dumps(summaries, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
