"""The ``cadlink`` command line."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np

from entities import CadlinkError

from . import __version__


def _positive(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not np.isfinite(x) or x <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0 (got {text})")
    return x


def _describe(args: argparse.Namespace) -> int:
    """Print the exact model of the bundled sample solids and check their meshes."""
    from samples.shapes import sample_solids

    tol = args.tolerance
    print(f"cadlink {__version__}: bundled sample solids, tessellated at chordal "
          f"tolerance {tol:g}")
    head = (f"{'solid':14s} {'+ent':>4s} {'-ent':>4s} {'type I/II':>9s}  "
            f"{'world box (min .. max)':40s} {'faces':>7s} {'tight':>5s} "
            f"{'mesh vol':>10s} {'exact vol':>10s} {'rel err':>9s} {'ms':>6s}")
    print(head)
    print("-" * len(head))
    ok = True
    for solid, volume in sample_solids():
        t0 = time.perf_counter()
        mesh = solid.tessellate(tol)
        ms = 1e3 * (time.perf_counter() - t0)
        lo, hi = solid.bounds()
        kinds = [e.kind for e in solid.positives]
        box = f"{np.round(lo, 3).tolist()} .. {np.round(hi, 3).tolist()}"
        rel = (mesh.volume - volume) / volume
        ok &= bool(mesh.is_watertight)
        print(f"{solid.name.rsplit('/', 1)[-1]:14s} {len(solid.positives):4d} "
              f"{len(solid.negatives):4d} {kinds.count('I'):4d}/{kinds.count('II'):<4d}  "
              f"{box:40s} {len(mesh.faces):7d} {'yes' if mesh.is_watertight else 'NO':>5s} "
              f"{mesh.volume:10.6f} {volume:10.6f} {rel:9.2e} {ms:6.0f}")
    return 0 if ok else 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``cadlink`` and its subcommands."""
    parser = argparse.ArgumentParser(
        prog="cadlink", description="Exact collision detection between solids of analytic "
                                    "surface entities.")
    parser.add_argument("--version", action="version", version=f"cadlink {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    d = sub.add_parser("describe", help="show the bundled sample solids: entities, exact "
                                        "bounds, and their tessellation")
    d.add_argument("--tolerance", type=_positive, default=1e-3,
                   help="chordal tolerance of the meshes (stage units, default 1e-3)")
    d.set_defaults(func=_describe)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; bad input exits with status 2 and one message."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CadlinkError as exc:
        print(f"cadlink: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
