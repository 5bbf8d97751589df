"""``catjump solve CONFIG --out DIR``: optimise a jump and write the run folder."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("solve", help="optimise the motion of a problem config",
                       description="Solve a jump problem (TOML config) with direct collocation "
                                   "and Ipopt; write trajectory.csv, solution.json, summary.png.")
    p.add_argument("config", help="problem config (TOML), e.g. problems/wall_roof_jump.toml")
    p.add_argument("--out", required=True, help="output run folder")
    p.add_argument("--warm-start", metavar="RUN_DIR", help="start from a previous run's solution")
    p.add_argument("--no-plots", action="store_true", help="skip summary.png")
    p.add_argument("--quiet", action="store_true", help="no per-iteration progress")
    p.add_argument("--refine", type=float, metavar="TOL", default=None,
                   help="then refine the meshes until every interval's re-integration defect "
                        "is below TOL [rad, m] (jump.refine; writes refinement.json)")
    p.add_argument("--refine-rounds", type=int, default=3, metavar="N",
                   help="re-solves of --refine (default 3)")
    p.add_argument("--coarse-start", type=int, metavar="K", default=None,
                   help="solve first on every phase's intervals divided by K, then the "
                        "config's mesh from that solution (overrides [solver] coarse_start)")
    p.set_defaults(func=run)


def run(args) -> int:
    from catjump_opt.config import load_config
    from catjump_opt.jump.solve import load_warm_start, solve_jump, write_run
    from catjump_opt.ocp.solve import print_progress

    cfg = load_config(args.config)
    if args.coarse_start is not None:
        if args.coarse_start < 1:
            print(f"catjump solve: --coarse-start must be an integer >= 1, got "
                  f"{args.coarse_start}", file=sys.stderr)
            return 2
        cfg = replace(cfg, coarse_start=args.coarse_start)
    warm = load_warm_start(args.warm_start) if args.warm_start else None
    progress = None if args.quiet else print_progress(stream=sys.stdout, every=5)
    print(f"catjump solve {args.config}: {len(cfg.phases)} phases "
          f"({' -> '.join(p.contact for p in cfg.phases)}), {cfg.transcription}")
    sol = solve_jump(cfg, warm_start=warm, progress=progress)
    refined = None
    if args.refine is not None:
        from catjump_opt.jump.refine import refine_jump

        refined = refine_jump(cfg, tol=args.refine, max_rounds=args.refine_rounds, first=sol,
                              progress=progress, log=print)
        sol = refined.solution
    out = write_run(sol, Path(args.out), plots=not args.no_plots)
    if refined is not None:
        from catjump_opt.io import write_json

        write_json(out / "refinement.json", refined.to_dict())
        print(f"refinement: {'converged' if refined.converged else 'NOT converged'} "
              f"(tolerance {args.refine:g}); wrote refinement.json")
    r = sol.result
    v = r.max_violation
    if sol.coarse is not None:
        c = sol.coarse
        print(f"coarse start: {c.intervals} intervals (/{c.divisor}), {c.iterations} "
              f"iterations, {c.status}, {c.time_s:.2f} s"
              + ("" if c.used else " — NOT used (failed), the fine mesh started cold"))
    if r.predictor is not None:
        pr = r.predictor
        print("warm start: " + (
            f"moved along the previous solution's tangent (step {pr['step']:.3g}"
            + (f", shortened to {pr['max_step']:g}" if pr["shortened"] else "")
            + f", {pr['active_rows']} active rows, {pr['time_s']:.2f} s"
            + f"; Ipopt's barrier from {pr['mu_init']:g})"
            if pr["used"]
            else "the tangent could not be computed; started from the previous solution"))
    print(f"status: {r.status}  success: {r.success}")
    print(f"iterations: {r.iterations}  objective: {r.objective:.6g}  "
          f"solve: {r.solve_time_s:.2f} s (build {r.build_time_s:.2f} s, "
          f"setup {sol.setup_time_s:.2f} s)")
    if r.compiled_blocks:
        print(f"derivatives: compiled C for {len(r.compiled_blocks)} blocks (the cache)")
    else:
        print("derivatives: CasADi's virtual machine; `CATJUMP_CODEGEN=on catjump solve ...` "
              "compiles them once (the wall jump: 45-95 s of gcc, by machine); later solves "
              "of this model (any floor, wall or roof) evaluate them about 10x faster (the "
              "wall jump's cold solve: 3.6 -> 1.5 s on the machine of docs/performance.md's "
              "tenth round)")
    print(f"worst violation: {v.value:.2e} in {v.phase}, node {v.node}, "
          f"{v.constraint} [{v.component}]")
    for ph in sol.phase_times():
        print(f"  {ph['name']:<10} {ph['contact']:<8} {ph['t_start']:.3f} -> "
              f"{ph['t_end']:.3f} s")
    res = sol.resolution()["max_position_defect"]
    finite = {k: v for k, v in res.items() if isinstance(v, float)}
    if finite:
        ranked = {k: (float("inf") if v != v else v) for k, v in finite.items()}  # nan: blew up
        name, worst = max(ranked.items(), key=lambda kv: kv[1])
        note = "" if worst <= 1e-2 else (" — not resolved by the mesh there: a simulation "
                                         "will not follow it (see --refine, README)")
        print(f"resolution: worst local re-integration defect {worst:.1e} rad/m in "
              f"{name}{note}")
    print(f"wrote {out}/trajectory.csv, solution.json" + ("" if args.no_plots
                                                          else ", summary.png"))
    if not r.success:
        print("catjump solve: the solve FAILED (files written, marked success: false)",
              file=sys.stderr)
    return 0 if r.success else 1
