"""Generic multi-phase direct-collocation engine (CasADi + Ipopt).

Describe a problem with :class:`PhaseSpec`, :class:`LinkSpec` and :class:`ProblemSpec`, pick a
transcription (:class:`HermiteSimpson` or :class:`Radau`), and call :func:`solve`.
"""

from catjump_opt.ocp.build import NLP, PhaseValues, RowInfo, VarInfo, build
from catjump_opt.ocp.guess import (
    Guess,
    PhaseGuess,
    WarmStart,
    from_result,
    from_trajectory,
    linear,
)
from catjump_opt.ocp.solve import SolverCache, SolveResult, Violation, print_progress, solve
from catjump_opt.ocp.spec import (
    BoundaryConstraint,
    LinkSpec,
    PathConstraint,
    PhaseSpec,
    ProblemSpec,
    continuity,
)
from catjump_opt.ocp.transcription import HermiteSimpson, Radau

__all__ = [
    "NLP", "BoundaryConstraint", "Guess", "HermiteSimpson", "LinkSpec", "PathConstraint",
    "PhaseGuess", "PhaseSpec", "PhaseValues", "ProblemSpec", "Radau", "RowInfo", "SolveResult",
    "SolverCache", "VarInfo", "Violation", "WarmStart", "build", "continuity", "from_result",
    "from_trajectory", "linear", "print_progress", "solve",
]
