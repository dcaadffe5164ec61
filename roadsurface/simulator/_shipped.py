"""The shipped, generated catalog files (``transitions``, ``protocol``): where they lie and their generator CLI."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from importlib import resources
from pathlib import Path


def shipped_catalog_path(filename: str) -> Path:
    """Where the package keeps the generated catalog CSV ``filename`` (``roadsurface/data/reference/``)."""
    return Path(str(resources.files("roadsurface.data").joinpath(f"reference/{filename}")))


def generator_main(filename: str, csv_text: Callable[[], str], argv: list[str] | None = None) -> int:
    """Write (``--force``) or check (``--check``) the shipped catalog ``filename`` against ``csv_text()``."""
    from .._io import check_output_file, write_text

    ap = argparse.ArgumentParser(description=f"Generate roadsurface/data/reference/{filename}.")
    ap.add_argument("--out", type=Path, default=None, help="Where to write (default: the package's file).")
    ap.add_argument("--force", action="store_true", help="Overwrite an existing file.")
    ap.add_argument("--check", action="store_true", help="Only check that the file equals the generator's output.")
    args = ap.parse_args(argv)
    out = args.out or shipped_catalog_path(filename)
    text = csv_text()
    if args.check:
        same = out.exists() and out.read_text(encoding="utf-8") == text
        print(f"{out}: {'up to date' if same else 'differs from the generator'}")
        return 0 if same else 1
    check_output_file(out, args.force)
    write_text(out, text, force=args.force)
    print(f"wrote {out} ({len(text.splitlines()) - 1} runs)")
    return 0
