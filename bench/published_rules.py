"""How many plans made with the published generator's height rules break our physical rules.

    .venv/bin/python bench/published_rules.py [--samples 10400] [--seed 7]

Generates rows with the published rules (paper profile, the paper's task mix), writes them in the
published format and runs ``alphaspace validate`` on them; then the same scenes with our oracle.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from alphaspace.dataset import GenerateConfig, kind_schedule, make_sample
from alphaspace.validate import validate_path, write_published


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_400)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        for heights in ("published", "oracle"):
            config = GenerateConfig(samples=args.samples, profile="paper", heights=heights, seed=args.seed)
            rows = [make_sample(config, i, kind) for i, kind in enumerate(kind_schedule(config))]
            path = Path(folder) / f"{heights}.jsonl"
            write_published(rows, path)
            print(f"## {heights} height rules\n")
            print(validate_path(path).describe(examples=1))
            print()


if __name__ == "__main__":
    main()
