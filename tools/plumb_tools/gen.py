"""plumb-gen: write a recording with truth columns for one scenario."""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields, replace

from .model import SignalParams, effective_sigma, generate
from .recording import Recording, write_recording

# Scenarios of ALGORITHMS.md section 5: changes from the SignalParams defaults.
SCENARIOS: dict[str, tuple[str, dict]] = {
    "ideal": ("ideal model: constant alpha_r, undamped linear oscillation, white noise", {}),
    "damped": ("damped oscillation (xi = 0.2 1/s)", {"xi": 0.2}),
    "nonlinear": ("large oscillation, ODE with sin(alpha_v) integrated (A = 0.3 rad)",
                  {"nonlinear": True, "amp": 0.3}),
    "w-offset": ("true w 2 % above the nominal one", {"omega_offset_pct": 2.0}),
    "disturbance": ("harmonic disturbance 3 % off w, amplitude 2 sigma",
                    {"dist_amp": 2e-5, "dist_hz": 2.06}),
    "drift": ("slow drift of alpha_r (1e-6 rad/s) and of w (0.1 %/s)",
              {"alpha_r_drift": 1e-6, "omega_drift_pct_per_s": 0.1}),
    "step": ("step of alpha_r (+1e-4 rad) half way", {"step_rad": 1e-4, "step_at_s": "half"}),
    "unstable": ("unstable equilibrium (inverted pendulum), short interval",
                 {"equilibrium": "unstable", "duration_s": 1.0, "amp": 1e-6}),
    "quantised": ("sensor quantisation: LSB 2e-5 rad, no other noise",
                  {"sigma": 0.0, "lsb": 2e-5}),
}


def scenario_params(name: str, **overrides) -> SignalParams:
    """Parameters of a named scenario with optional overrides (None = keep)."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; one of {', '.join(SCENARIOS)}")
    p = replace(SignalParams(), **{k: v for k, v in SCENARIOS[name][1].items() if v != "half"})
    p = replace(p, **{k: v for k, v in overrides.items() if v is not None})
    if SCENARIOS[name][1].get("step_at_s") == "half" and overrides.get("step_at_s") is None:
        p = replace(p, step_at_s=p.duration_s / 2.0)
    return p


def _parser() -> argparse.ArgumentParser:
    lines = "\n".join(f"  {k:12s} {v[0]}" for k, v in SCENARIOS.items())
    ap = argparse.ArgumentParser(
        prog="plumb-gen",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Write a synthetic angle-sensor recording (CSV) with truth columns "
                    "true_alpha_r, true_alpha_c, true_alpha_s.",
        epilog=f"scenarios:\n{lines}\n\nexamples:\n"
               "  plumb-gen ideal -o ideal.csv --duration-s 20 --seed 3\n"
               "  plumb-gen nonlinear -o big.csv --amp 0.5 --meta big.json\n"
               "Identical arguments (and --seed) give identical files.")
    ap.add_argument("scenario", choices=list(SCENARIOS), metavar="SCENARIO",
                    help="one of: " + ", ".join(SCENARIOS))
    ap.add_argument("-o", "--output", required=True, help="recording CSV to write")
    ap.add_argument("--meta", help="also write the parameters as JSON here")
    d = SignalParams()
    for f in fields(SignalParams):
        if f.name == "extra":
            continue
        opt = "--" + f.name.replace("_", "-")
        if f.type in ("bool",) or isinstance(getattr(d, f.name), bool):
            ap.add_argument(opt, dest=f.name, action=argparse.BooleanOptionalAction, default=None,
                            help=f"(default: scenario's, base {getattr(d, f.name)})")
        elif f.name == "equilibrium":
            ap.add_argument(opt, dest=f.name, choices=["stable", "unstable"], default=None)
        elif f.name == "seed":
            ap.add_argument(opt, dest=f.name, type=int, default=None, help="noise seed (default 1)")
        else:
            ap.add_argument(opt, dest=f.name, type=float, default=None,
                            help=f"(default: scenario's, base {getattr(d, f.name)})")
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = _parser()
    from .busio import add_version
    add_version(ap)
    a = ap.parse_args(argv)
    over = {f.name: getattr(a, f.name) for f in fields(SignalParams) if f.name != "extra"}
    try:
        p = scenario_params(a.scenario, **over)
        t, angle, truth = generate(p)
        write_recording(a.output, Recording(t, angle, truth))
        if a.meta:
            meta = {"scenario": a.scenario, "params": p.to_dict(),
                    "sigma_effective": effective_sigma(p), "samples": len(t)}
            with open(a.meta, "w") as f:
                json.dump(meta, f, indent=2)
    except (ValueError, RuntimeError, OSError) as e:
        print(f"plumb-gen: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
