"""`solver.warm_up`: what a fit imports, loaded ahead (monocap video runs it beside the detection)."""

from __future__ import annotations

import builtins
import subprocess
import sys


def test_warm_up_imports_the_fit_dependencies_in_a_new_process() -> None:
    code = (
        "import sys, solver\n"
        "before = {m for m in ('jax', 'optimistix', 'scipy.signal') if m in sys.modules}\n"
        "solver.warm_up()\n"
        "after = {m for m in ('jax', 'optimistix', 'scipy.signal') if m in sys.modules}\n"
        "print(sorted(before), sorted(after))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[] ['jax', 'optimistix', 'scipy.signal']"


def test_warm_up_never_raises(monkeypatch) -> None:
    import solver

    real = builtins.__import__

    def broken(name, *args, **kwargs):
        if name.startswith("scipy"):
            raise ImportError(f"no module named {name!r} (simulated)")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", broken)
    assert solver.warm_up() == 0
