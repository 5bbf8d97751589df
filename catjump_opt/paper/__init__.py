"""Reproductions of the paper's section 3.2-3.3 experiments (Fig. 7, 9-11, 13-14).

One module per experiment; each exposes a frozen configuration dataclass, a ``run_*``
function returning a frozen result dataclass, and a ``write_*`` function writing CSV + JSON.
"""
