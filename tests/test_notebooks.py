"""Execute every notebook in ``notebooks/`` headless and require that no cell fails.

Each notebook runs top to bottom in a fresh ``python3`` kernel (nbclient) with a temporary
working directory, so it cannot rely on the repository being the current directory or on
state left by another notebook; every notebook writes its own outputs into a temporary
directory (``TMPDIR`` points into pytest's ``tmp_path`` here).  The notebooks carry their own
checks (``assert`` against closed forms, conservation laws, a second transcription,
``check_run``), so an error in any cell — a broken API or a failed check — fails this test.
The committed notebooks are not modified: the executed copy is discarded.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

pytestmark = pytest.mark.slow

NOTEBOOKS_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
#: The notebooks the README and docs/notebooks.md promise.
EXPECTED = ("01_model", "02_stance_control", "03_air_lq", "04_iterative_learning",
            "05_wall_roof_jump", "06_your_own_problem")
#: Per-cell timeout [s]; the jump solves take about a minute each on 2 cores.
CELL_TIMEOUT = 600
#: Committed notebooks must stay small enough to render on GitHub [bytes].
MAX_NOTEBOOK_BYTES = 1_500_000


def test_all_expected_notebooks_exist():
    names = {p.stem for p in NOTEBOOKS}
    missing = [n for n in EXPECTED if n not in names]
    assert not missing, f"missing notebooks: {missing}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_committed_with_outputs_and_small(path: Path):
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, f"{path.name}: no code cells"
    assert all(c.get("outputs") is not None for c in code)
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors, f"{path.name}: committed with an error output: {errors[0].get('ename')}"
    assert any(c.outputs for c in code), f"{path.name}: committed without executed outputs"
    assert path.stat().st_size < MAX_NOTEBOOK_BYTES, f"{path.name}: {path.stat().st_size} bytes"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_without_errors(path: Path, tmp_path: Path, monkeypatch):
    cwd = tmp_path / "cwd"
    tmp = tmp_path / "tmp"
    cwd.mkdir()
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))  # the kernel's tempfile.mkdtemp() lands in tmp_path
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:  # start from a clean slate: no outputs carried over
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
    client = nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3",
                                     allow_errors=False,
                                     resources={"metadata": {"path": str(cwd)}})
    t0 = time.perf_counter()
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as err:
        pytest.fail(f"{path.name}: a cell failed:\n{err}")
    elapsed = time.perf_counter() - t0
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    # every notebook shows at least one figure
    assert any("image/png" in o.get("data", {}) for o in outputs), f"{path.name}: no figure"
    # nothing was written into the working directory: outputs go to the notebook's temp dir
    assert not list(cwd.iterdir()), f"{path.name} wrote {list(cwd.iterdir())}"
    assert list(tmp.glob("catjump_nb*")), f"{path.name}: no output folder in the temp dir"
    print(f"{path.name}: {elapsed:.1f} s")
