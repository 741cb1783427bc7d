"""Write the tiny contract-conforming ONNX models the Rust tests load (tests/fixtures/tiny/).

    .venv/bin/python tools/make_fixtures.py

The models come from the training tools' own nets and exporter (`vmsr_train.export`), so the
runtime is tested against exactly what training ships, only smaller: a 32x24 image, 16
features, K = 4, Hd = 32, T = 3 (short, so tests see several subroutine switches quickly).
Untrained (seeded init) — the tests check plumbing and contracts, not behaviour. The bad
variants (truncated, renamed, wrong role, ...) are derived from these in the Rust tests.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

from vmsr_train.export import export_fresh  # noqa: E402
from vmsr_train.nets import ModelSpec  # noqa: E402

TINY = ModelSpec(
    image_height=24,
    image_width=32,
    num_subroutines=4,
    hidden_size=32,
    subroutine_length=3,
    backbone="small",
    feature_size=16,
)


def main() -> None:
    out = ROOT / "tests" / "fixtures" / "tiny"
    errs = export_fresh(out, TINY, seed=7, meta=True)
    total = 0
    for p in sorted(out.glob("*.onnx")):
        total += p.stat().st_size
        print(f"{p.relative_to(ROOT)}: {p.stat().st_size} bytes, parity {errs[p.stem]:.1e}")
    if total > 2_000_000:
        raise SystemExit(f"fixtures are {total} bytes, over the 2 MB budget")


if __name__ == "__main__":
    main()
