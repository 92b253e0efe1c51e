"""The adaptive guidance's `surfaces` campaign on the monolithic sampled loop.

    python -m studies.surfaces_campaign [--samples 40] [--horizon T] [--no-fuel-limiter]
                                        [--stop 300] [--step 0.02] [--json OUT]

Vehicle k is studies.sweep's draw k (seed 0, level 0.1, the 25 coefficients,
redrawn inside Theta), the run is the adaptive side of studies.hedging_compare
(scenario `surfaces`, the plant's fuel limiter, the deflection guidance on),
stepped by hypersonic.closed_loop.SampledLoop, which equals the co-simulation's
Gauss-Seidel run bit for bit (tests/test_monolithic.py) at a fraction of its
cost. --horizon sets the deflection guidance's predicted-position horizon T_p
(hypersonic.laws.deflection_guidance.HORIZON by default; 0: the barrier without the
predicted terms, the law before them). One line per vehicle, then the counts;
measured on the controller's commands as the surfaces climb's summary is:
saturated_time_s is the time with a commanded position past delta_max or a
commanded rate (backward difference) past the rate limit.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from hypersonic.closed_loop import SampledLoop
from hypersonic.components.guidance import with_horizon
from hypersonic.laws.deflection_guidance import HORIZON
from hypersonic.params import DEG, DELTA_MAX, DELTA_RATE_MAX
from hypersonic.scenario import SURFACES


def parameters(sample: int, fuel_limiter: bool = True) -> dict[str, object]:
    """The adaptive run's parameter set of vehicle `sample` (studies.hedging_compare's)."""
    from studies import climb
    from studies.hedging_compare import adaptive_extra
    from studies.sweep import Campaign

    s = SURFACES
    extra = {**s.vehicle_parameters(), **adaptive_extra(s)}
    if not fuel_limiter:
        extra.pop("plant.fuel_limiter", None)
    c = Campaign(guided=True, kappa=s.kappa_star, extra=extra, v_initial=s.V0,
                 v_final=s.V_inf, qbar=s.qbar, alpha_deg=s.alpha_deg, stop=s.stop_guided)
    multipliers, _ = c.draw(sample)
    return climb.guided_parameters(c.v_initial, c.v_final, c.qbar, c.alpha_deg * DEG,
                                   s.saturate, multipliers, kappa_star=c.kappa, extra=c.extra)


def run(sample: int, horizon: float = HORIZON, fuel_limiter: bool = True,
        stop: float = SURFACES.stop_guided, step: float = SURFACES.step) -> dict:
    """One vehicle's climb: its row (see the module docstring)."""
    import numpy as np

    loop = SampledLoop(parameters(sample, fuel_limiter),
                       specs={"guidance": with_horizon(horizon)})
    wall = time.perf_counter()
    frame = loop.run(stop, step, stop_when_choked=True, commands=True)
    wall = time.perf_counter() - wall
    cmd = np.vstack([frame["controller.delta_c_cmd"].to_numpy(),
                     frame["controller.delta_e_cmd"].to_numpy()])
    rate = np.zeros_like(cmd)
    rate[:, 1:] = np.diff(cmd, axis=1) / step
    bad = (np.abs(cmd) > DELTA_MAX).any(axis=0) | (np.abs(rate) > DELTA_RATE_MAX).any(axis=0)
    events = frame.attrs["events"]
    return {"sample": sample, "choked": bool(events),
            "choke_time": events[0]["time"] if events else math.nan,
            "end_time": float(frame["time"].iloc[-1]),
            "max_abs_delta_c_deg": float(np.abs(cmd[0]).max() / DEG),
            "max_abs_delta_e_deg": float(np.abs(cmd[1]).max() / DEG),
            "max_abs_delta_rate_deg_s": float(np.abs(rate).max() / DEG),
            "saturated_time_s": float(np.count_nonzero(bad[1:]) * step),
            "min_phi_margin": float((frame["plant.Phi_ch"] - frame["plant.Phi"]).min()),
            "final_V_error": float(frame["plant.V"].iloc[-1] - SURFACES.V_inf),
            "max_kappa_h": float(frame["guidance.kappa_h"].max()),
            "deflection_outside_steps": int((~frame["guidance.deflection_inside"]
                                             .astype(bool)).sum()),
            "wall_s": wall}


def summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if not r["choked"]]
    return {"samples": len(rows), "choked": len(rows) - len(ok),
            "choked_samples": [r["sample"] for r in rows if r["choked"]],
            "with_saturated_time": sum(r["saturated_time_s"] > 0 for r in rows),
            "max_abs_delta_deg (not choked)": max((max(r["max_abs_delta_c_deg"],
                                                       r["max_abs_delta_e_deg"]) for r in ok),
                                                  default=math.nan),
            "max_abs_rate_deg_s (not choked)": max((r["max_abs_delta_rate_deg_s"] for r in ok),
                                                   default=math.nan),
            "min_phi_margin (not choked)": min((r["min_phi_margin"] for r in ok),
                                               default=math.nan),
            "max_abs_final_V_error (not choked)": max((abs(r["final_V_error"]) for r in ok),
                                                      default=math.nan)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.surfaces_campaign",
                                description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=40)
    p.add_argument("--first", type=int, default=0, help="first vehicle (0)")
    p.add_argument("--horizon", type=float, default=HORIZON,
                   help=f"the deflection guidance's T_p [s] ({HORIZON:g}; 0: none)")
    p.add_argument("--no-fuel-limiter", action="store_true")
    p.add_argument("--stop", type=float, default=SURFACES.stop_guided)
    p.add_argument("--step", type=float, default=SURFACES.step)
    p.add_argument("--json", type=Path, default=None, help="write the rows and counts here")
    a = p.parse_args(argv)
    if a.samples < 0 or a.first < 0 or not (math.isfinite(a.horizon) and a.horizon >= 0.0) \
            or not a.stop > 0.0 or not a.step > 0.0:
        p.error("--samples, --first must be >= 0, --horizon finite >= 0, --stop and --step > 0")
    rows = []
    for k in range(a.first, a.first + a.samples):
        rows.append(run(k, a.horizon, not a.no_fuel_limiter, a.stop, a.step))
        print(json.dumps(rows[-1]), flush=True)
    counts = summary(rows)
    print(json.dumps(counts, indent=1))
    if a.json is not None:
        a.json.write_text(json.dumps({"horizon": a.horizon, "fuel_limiter": not a.no_fuel_limiter,
                                      "step": a.step, "stop": a.stop, "rows": rows,
                                      "summary": counts}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
