"""``catjump simulate CONFIG --out DIR``: one hybrid simulation from a TOML config.

See :mod:`catjump_opt.track.simconfig` for the config keys.  Writes ``simulation.csv`` (the
trajectory.csv columns, knot = 0) and ``simulation.json`` (events, final mode, timing).
"""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("simulate", help="run one hybrid simulation from a TOML config",
                       description="Simulate the robot (hold, zero, open-loop or TVLQR control, "
                                   "disturbances, mass mismatch); write simulation.csv.")
    p.add_argument("config", help="simulation config (TOML)")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=run)


def run(args) -> int:
    from catjump_opt.io import write_json
    from catjump_opt.track.results import write_simulation_csv
    from catjump_opt.track.simconfig import load_simulate_config, run_simulate

    cfg = load_simulate_config(args.config)
    res, hy, ctrl = run_simulate(cfg)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_simulation_csv(out / "simulation.csv", res, hy)
    sat = getattr(ctrl, "saturation_fraction", None)
    if sat is None:
        sat = ctrl.n_saturated / max(ctrl.n_calls, 1)
    write_json(out / "simulation.json", {
        "config": str(args.config), "controller": cfg.kind, "status": res.status,
        "t_final": res.t_final, "final_mode": res.mode[-1],
        "events": [{"t": e.t, "name": e.name, "before": e.mode_before, "after": e.mode_after}
                   for e in res.events],
        "saturation_fraction": sat, "n_steps": res.n_steps,
        "wall_time_s": res.wall_time, "realtime_factor": res.realtime_factor,
    })
    print(f"catjump simulate {args.config}: {cfg.kind}, {res.t_final:.3f} s simulated, "
          f"{len(res.events)} events, final mode {res.mode[-1]}, "
          f"realtime x{res.realtime_factor:.1f}")
    print(f"wrote {out}/simulation.csv, simulation.json")
    return 0
